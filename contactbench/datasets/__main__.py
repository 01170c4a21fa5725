"""``python -m contactbench.datasets``: the ``contactbench dataset`` commands on their own."""

from contactbench.datasets.cli import dataset_app

dataset_app(prog_name="contactbench dataset")
