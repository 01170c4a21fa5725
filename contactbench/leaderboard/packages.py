"""Policy packages as uploads: zip a package directory, unpack an upload safely.

Both sides use it: the client (``leaderboard verify --server``) zips, the
server unpacks; neither needs the web framework for it.
"""

from __future__ import annotations

import hashlib
import io
import stat
import zipfile
from pathlib import Path, PurePosixPath

from contactbench.leaderboard.submissions import SubmissionError

MAX_PACKAGE_UNPACKED = 512 << 20
MAX_PACKAGE_FILES = 5000


def unpack_package(data: bytes, dest: Path, *, max_unpacked: int = MAX_PACKAGE_UNPACKED,
                   max_files: int = MAX_PACKAGE_FILES) -> tuple[Path, str]:
    """Unzip an uploaded policy package safely; its root and content SHA-256.

    Rejects (``SubmissionError``, nothing left behind) archives with
    absolute or ``..`` paths, links, too many files, too many unpacked bytes
    or no ``policy.json`` at the top (or in its one top-level folder).
    """
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        raise SubmissionError("the package must be a .zip of the policy-package directory "
                              "(`contactbench leaderboard verify` makes it for you)", 400
                              ) from None
    infos = zf.infolist()
    if len(infos) > max_files:
        raise SubmissionError(f"the package has {len(infos)} files; at most {max_files}", 413)
    if sum(i.file_size for i in infos) > max_unpacked:
        raise SubmissionError(f"the package unpacks to more than {max_unpacked} bytes", 413)
    digest = hashlib.sha256()
    files = []
    for info in infos:
        name = info.filename
        path = PurePosixPath(name)
        mode = info.external_attr >> 16
        if "\\" in name or path.is_absolute() or ".." in path.parts or not path.parts or \
                name.startswith("/") or (mode and stat.S_ISLNK(mode)):
            raise SubmissionError(f"the package holds an unsafe path {name[:100]!r} (absolute,"
                                  " '..', backslash or a link); zip plain files only")
        if not info.is_dir():
            files.append(info)
    for info in sorted(files, key=lambda i: i.filename):
        content = zf.read(info)
        digest.update(info.filename.encode() + b"\0" + content + b"\0")
        target = dest.joinpath(*PurePosixPath(info.filename).parts)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content)
    tops = sorted({PurePosixPath(i.filename).parts[0] for i in files})
    root = dest
    if not (dest / "policy.json").is_file() and len(tops) == 1 and (dest / tops[0]).is_dir():
        root = dest / tops[0]
    if not (root / "policy.json").is_file():
        raise SubmissionError("the package has no policy.json at its top (or in its single "
                              "top-level folder); zip the policy-package directory")
    return root, digest.hexdigest()


def zip_package(directory: Path) -> bytes:
    """Zip a policy-package directory (what ``verify --server`` uploads)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(Path(directory).rglob("*")):
            if path.is_symlink():
                raise ValueError(f"{path} is a link; policy packages hold plain files only")
            if path.is_file() and "__pycache__" not in path.parts:
                zf.write(path, path.relative_to(directory).as_posix())
    return buf.getvalue()


__all__ = ["MAX_PACKAGE_FILES", "MAX_PACKAGE_UNPACKED", "unpack_package", "zip_package"]
