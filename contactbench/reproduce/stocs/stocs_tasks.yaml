# STOCS tasks of thesis Tables 4.1 (2-D) and 4.2 (3-D). Schema (version 2), field by field:
# README.md, "STOCS tasks file"; loader: contactbench.reproduce.stocs.tasks (unknown, missing
# or mistyped fields are errors).
#
# Units: m, kg, s, rad. Poses: 3-D [x, y, z, qx, qy, qz, qw]; planar [x, z, theta] in the x-z
# plane (theta counter-clockwise, i.e. about -y). Manipulator contact: points and inward normals
# in the object frame. inertia is about the COM in object axes; left out, it is computed from
# the mesh at uniform density and scaled to the mass (and com from the mesh when com is left
# out). oracle: d_min = duplicate radius (STOCS-3D add_threshold), d_max = activity threshold
# (STOCS-3D active_threshold). settle: "always" / "fallback" (only when a stand-in is used) /
# "never": move start and goal along z until the object touches the support below; "rest":
# also tilt it to the nearest resting pose. mu_strategy: IPOPT's barrier update,
# adaptive (default) or monotone. proximal_weight: weight of a proximal term that keeps each
# inner solve near the current iterate (default 0, as the thesis).
# relaxation: box tolerance on every pose coordinate of the first / last knot (default 1e-3).
# Mesh entries: an asset name, or {asset, scale, linear, pose: {translation, rotation},
# resolution_m};
# "stocs3d:<name>" meshes are read from --assets-dir / $CONTACTBENCH_ASSETS_DIR, else the
# fallback (a procedural stand-in in the same frame) is used.
# Sources: [facts] tasks_facts.json of the STOCS-3D assets folder (its task configurations);
# [cfg] other STOCS-3D cfg/*.py files; [thesis] chapter 4 (T = 10, dt 0.1, mu 1 / 0.5 in 2-D).
# Point clouds: the resolution is chosen so that the cloud holds about the thesis' "# Point";
# STOCS-3D itself sampled at 5 mm (2 mm for the cube), which gives other counts.
# SDF bounds: a box around the motion, roomy in z (outside a cropped grid the SDF is only a
# lower bound, which reads as penetration).

version: 2
tasks:
  # ------------------------------------------------------------------ Table 4.1 (2-D)
  - name: uneven_dented_push
    table: "4.1"
    row: Uneven / Dented (push)
    planar: true
    object:
      asset: dented_2d
      planar_contour: true
      cloud_resolution_m: 0.00047
    environment:
      asset: uneven_2d
      sdf_resolution_m: 0.002
      bounds: [[-0.3, -0.01, -0.04], [0.3, 0.01, 0.25]]
    start: [-0.08, 0.0, 0.0]
    goal: [0.08, 0.0, 0.0]
    # "rest": dropped flat, the square stands on one corner 3 cm beside its COM, which the
    # push on its left face cannot hold at rest (P_0 infeasible).
    settle: rest
    manipulator_contact:
      points: [[-0.03, 0.0, 0.04], [-0.03, 0.0, 0.025]]
      normals: [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    mu_env: 0.5
    mu_mnp: 1.0
    mass: 0.1
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.01}
    thesis: {points: 543, outer_iters: 4, index_points: 9.05, time_s: 30.83}
    source: "[thesis] Table 4.1 row 1, Fig. 4.3(a); shapes, poses and contact are ours"
    stand_in: >-
      The thesis' shapes are not published: a 60 mm square with a 30 x 12 mm V dent in its
      bottom, pushed 16 cm along x over a two-sine terrain (amplitudes 4 and 2 mm, slopes
      up to 21 deg), both extruded along y; the contour is sampled at 0.47 mm to get the
      thesis' 543 points.
    notes: Mass 0.1 kg as in thesis ch. 5; the thesis gives no mass or poses for 2-D.

  - name: tilted_hole_peg_insert
    table: "4.1"
    row: Tilted Hole / Tilted Peg (insert)
    planar: true
    object:
      asset: peg_2d
      planar_contour: true
      cloud_resolution_m: 0.001
    environment:
      asset: tilted_hole_2d
      sdf_resolution_m: 0.001
      bounds: [[-0.1, -0.01, -0.07], [0.1, 0.01, 0.2]]
    # Along the hole axis (sin 30, -cos 30) from 5 mm above the entrance to 40 mm deep.
    start: [-0.0025, 0.00433, 0.5235988]
    goal: [0.02, -0.034641, 0.5235988]
    settle: never
    # Two fingers pinch the peg's sides 10 mm below its top. A push on the top face cannot
    # hold the peg at rest anywhere in a slot this steep (mu_env 0.5 holds a peg on one wall
    # up to 26.6 deg of incline; this slot descends at 60 deg), and knot 0 is at rest:
    # with the push, the start could only lean on the lip inside its 1 mm relaxation and the
    # goal only be held by jamming between both walls (benchmarks/stocs_rest_lp.py,
    # BENCHMARKS.md).
    manipulator_contact:
      points: [[0.014, 0.0, 0.07], [-0.014, 0.0, 0.07]]
      normals: [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    mu_env: 0.5
    mu_mnp: 1.0
    mass: 0.1
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.01}
    # The peg's side slides over the lip's edge, where the SDF normal turns within a
    # millimetre: without a proximal term the steps do not shrink enough for the NLP's
    # linearised normals to match the checker's (3 of 11 copies solved; 0.5, 1, 2: 10, 10,
    # 9 of 11; the smallest weight of that plateau, BENCHMARKS.md).
    proximal_weight: 0.5
    thesis: {points: 214, outer_iters: 4, index_points: 12.93, time_s: 40.11}
    source: "[thesis] Table 4.1 row 2, Fig. 4.3(b); shapes, poses and contact are ours"
    stand_in: >-
      A 28 x 80 mm rectangular peg held at 30 deg and moved along its axis into a 30 mm slot
      tilted 30 deg (1 mm clearance per side) in a 0.2 x 0.08 m block, both extruded along y;
      the thesis' peg and hole dimensions are not published.
    notes: >-
      The manipulator pinches the peg (two side contacts); the thesis' figure shows a push,
      which no pose in this slot can resist at rest (see the comment above).

  - name: curve1_bean_slide
    table: "4.1"
    row: Curve 1 / Bean (slide)
    planar: true
    object:
      asset: bean_2d
      planar_contour: true
      cloud_resolution_m: 0.0024
    environment:
      asset: curve1_2d
      sdf_resolution_m: 0.002
      bounds: [[-0.3, -0.01, -0.03], [0.3, 0.01, 0.25]]
    start: [-0.12, 0.0, -0.0957067]
    goal: [0.08, 0.0, 0.0639128]
    settle: always
    manipulator_contact:
      points: [[-0.04, 0.0, 0.022], [-0.03955, 0.0, 0.0253], [-0.03955, 0.0, 0.0187]]
      normals: [[1.0, 0.0, 0.0], [0.964, 0.0, -0.265], [0.964, 0.0, 0.265]]
    mu_env: 0.5
    mu_mnp: 1.0
    mass: 0.1
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.01}
    thesis: {points: 100, outer_iters: 7, index_points: 9.43, time_s: 72.74}
    source: "[thesis] Table 4.1 row 3, Fig. 4.3(c); shapes, poses and contact are ours"
    stand_in: >-
      An 80 x 44 mm bean (ellipse with a 10 mm dimple on top) slid 20 cm across the valley
      z = 0.4 x^2, tilted to the local slope at start and goal; the thesis' curve is not
      published.
    notes: The start and goal angles follow the terrain slope; heights are settled onto it.

  - name: curve2_bean_slide
    table: "4.1"
    row: Curve 2 / Bean (slide)
    planar: true
    object:
      asset: bean_2d
      planar_contour: true
      cloud_resolution_m: 0.0024
    environment:
      asset: curve2_2d
      sdf_resolution_m: 0.002
      bounds: [[-0.3, -0.01, -0.045], [0.3, 0.01, 0.25]]
    start: [-0.12, 0.0, -0.3579098]
    goal: [0.12, 0.0, -0.3579098]
    settle: always
    manipulator_contact:
      points: [[-0.04, 0.0, 0.022], [-0.03955, 0.0, 0.0253], [-0.03955, 0.0, 0.0187]]
      normals: [[1.0, 0.0, 0.0], [0.964, 0.0, -0.265], [0.964, 0.0, 0.265]]
    mu_env: 0.5
    mu_mnp: 1.0
    mass: 0.1
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.01}
    thesis: {points: 100, outer_iters: 14, index_points: 14.29, time_s: 636.89}
    source: >-
      [thesis] Table 4.1 row 4 (object and # Point cells blank, merged: Bean / 100 inferred),
      Fig. 4.3(d); shapes, poses and contact are ours
    stand_in: >-
      The same bean slid 24 cm over a wave z = 15 sin(2 pi x / 0.25) mm (through a valley
      and over a 15 mm crest, slopes up to 21 deg); the thesis' curve is not published.
    notes: The straight-line initial guess cuts through the crest, as a hard case should.

  # ------------------------------------------------------------------ Table 4.2 (3-D)
  - name: plane_box_push
    table: "4.2"
    row: Plane / Box / Push
    object:
      asset: stocs3d:cube
      fallback: {asset: cube, pose: {translation: [0.025, 0.025, 0.0]}}
      cloud_resolution_m: 0.0043
    environment:
      asset: stocs3d:plane
      fallback: {asset: plane, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.002
      bounds: [[0.35, 0.35, -0.04], [0.65, 0.85, 0.2]]
    start: [0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0]
    goal: [0.5, 0.7, 0.0, 0.0, 0.0, 0.0, 1.0]
    settle: fallback
    manipulator_contact:
      points: [[0.025, 0.0, 0.04], [0.02, 0.0, 0.025], [0.03, 0.0, 0.025], [0.025, 0.0, 0.01]]
      normals: [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    com: [0.025, 0.025, 0.025]
    inertia: [[4.1666667e-5, 0.0, 0.0], [0.0, 4.1666667e-5, 0.0], [0.0, 0.0, 4.1666667e-5]]
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.01}
    thesis: {points: 764, outer_iters: 3, index_points: 5.75, time_s: 22.91}
    source: "[facts] plane_cube (thesis 'Box' = STOCS-3D 'cube')"
    stand_in: >-
      Without the assets folder: the procedural 5 cm cube moved into the STOCS-3D cube's
      corner frame and a 1 x 1 x 0.05 m slab for the plane; the geometry is the same.
    notes: >-
      The facts give the inertia about the cube's corner (2/3 m a^2 diagonal, -1/4 m
      a^2 off-diagonal); this uses the physically correct inertia about the COM, m a^2 / 6 =
      4.17e-5 kg m^2 on the diagonal. Point cloud at 4.3 mm (STOCS-3D: 2 mm, 4.3k points) to
      match the thesis' 764.

  - name: plane_shoe_push
    table: "4.2"
    row: Plane / Shoe / Push
    object:
      asset: stocs3d:shoe
      fallback: {asset: shoe, resolution_m: 0.0023}
      cloud_resolution_m: 0.003
    environment:
      asset: stocs3d:plane
      fallback: {asset: plane, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.05, 0.2, -0.04], [0.7, 0.8, 0.3]]
    start: [0.51, 0.51, 0.00065307, 0.00231579, -0.0020749, 0.00994673, 0.9999457]
    goal: [0.2, 0.51, 0.00065307, 0.00231579, -0.0020749, 0.00994673, 0.9999457]
    settle: fallback
    manipulator_contact:
      points: [[0.040351, 0.025581, 0.069064], [0.040524, 0.016156, 0.064304],
               [0.034509, 0.037068, 0.045343]]
      normals: [[-0.97812056, 0.07639362, -0.19350502], [-0.99510767, 0.05839668, -0.07969032],
                [-0.96353969, 0.03947309, 0.26463775]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    com: [0.0023813727825660993, 0.00675130593386466, 0.04072187405673684]
    inertia: [[0.000555555556, -1.6074131e-06, -9.6959082e-06],
              [-1.6074131e-06, 0.000138888889, -2.74914222e-05],
              [-9.6959082e-06, -2.74914222e-05, 0.000555555556]]
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    # STOCS-3D cfg/plane_shoe.py's pose relaxation (the thesis gives none); at 1e-3 it does
    # not converge.
    relaxation: {start: 0.01, goal: 0.01}
    oracle: {d_min: 0.005, d_max: 0.01}
    thesis: {points: 17890, outer_iters: 5, index_points: 4.2, time_s: 92.41}
    source: "[facts] plane_shoe"
    stand_in: >-
      Without the assets folder: a procedural sneaker of the scan's size (0.098 x 0.28 x
      0.10 m, toe to -y) from a flat sole and two ellipsoids with an ankle opening; smooth
      where the scan has a tread and seams, fuller than the scan (1.35e-3 against 0.72e-3
      m^3), so the facts' contact patch lies up to 1 cm inside its +x side.
    notes: Pushed 31 cm along -x from the side; cloud at 3 mm (stand-in 2.3 mm) for ~17.9k points.

  - name: plane_koala_pivot
    table: "4.2"
    row: Plane / Koala / Pivot
    object:
      asset: koala
      cloud_resolution_m: 0.00125
    environment:
      asset: stocs3d:plane
      fallback: {asset: plane, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.2, 0.1, -0.04], [0.8, 0.9, 0.35]]
    start: [0.5, 0.4, 0.0, 0.0, 0.0, 0.0, 1.0]
    goal: [0.5, 0.5, 0.09544157, -0.82665503, 0.01, 0.01, 0.56253129]
    # "rest": dropped in the cfg's goal orientation the stand-in lies on a patch 5 cm beside
    # its COM, which no push on the head holds at rest.
    settle: rest
    manipulator_contact:
      points: [[0.008, 0.0, 0.1894], [-0.004, 0.007, 0.1893], [-0.004, -0.007, 0.1893]]
      normals: [[-0.1381, 0.0, -0.9904], [0.0689, -0.1629, -0.9842], [0.0689, 0.1629, -0.9842]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    relaxation: {start: 0.01, goal: 0.01}
    oracle: {d_min: 0.001, d_max: 0.1}
    thesis: {points: 67359, outer_iters: 3, index_points: 4.91, time_s: 37.93}
    source: >-
      [cfg] plane_koala.py: start, goal orientation (111 deg about -x: tipped onto its back),
      tolerances 1e-2 and activity threshold 0.1; contact patch placed on our head
    stand_in: >-
      The koala mesh is not public: a 0.19 m sitting plush koala of fused ellipsoids (body,
      head, ears, nose, arms, feet), smooth where a plush toy has fur folds; cloud at 1.25 mm
      for ~67k points. Goal height re-settled onto the plane for this shape.
    notes: >-
      STOCS-3D runs this task without SD and TS; here the oracle is the one the command asks
      for. COM and inertia from the stand-in mesh.

  - name: plane_mustard_pivot
    table: "4.2"
    row: Plane / Mustard / Pivot
    object:
      asset: stocs3d:mustard
      fallback:
        asset: bottle
        pose: {translation: [-0.0153, -0.0233, -0.0031], rotation: [0.0, 0.0, -0.184688, 0.982797]}
      cloud_resolution_m: 0.0026
    environment:
      asset: stocs3d:plane
      fallback: {asset: plane, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.2, 0.2, -0.04], [0.8, 0.8, 0.3]]
    start: [0.5, 0.5, 0.05218423, 0.596026065817277, 0.3827864079656229, 0.38143182173357987,
            -0.5939168798006648]
    goal: [0.5, 0.44781577, 0.0031377, -0.001491419735130676, -0.0009578371103796977,
           -0.5403838925266848, 0.8414167260715417]
    settle: fallback
    manipulator_contact:
      points: [[-0.011, -0.017, 0.187], [-0.01, -0.025, 0.187], [-0.018, -0.02, 0.187],
               [-0.015, -0.026, 0.187], [-0.012, -0.022, 0.187]]
      normals: [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0],
                [0.0, 0.0, -1.0]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    com: [-0.015054331427098057, -0.02310937618792766, 0.07504227100332875]
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.01}
    thesis: {points: 8424, outer_iters: 3, index_points: 9.15, time_s: 95.44}
    source: "[facts] plane_mustard"
    stand_in: >-
      Without the assets folder: the procedural mustard-like bottle (0.095 x 0.060 x 0.19 m,
      superellipse body, shoulders, conical cap) turned and moved onto the scan's body axis;
      symmetric where the YCB bottle has its cap off-centre and a waist.
    notes: >-
      The facts' inertia matrix has a negative eigenvalue (-2.0e-5), so it is not a physical
      inertia; the inertia is computed from the mesh (0.1 kg, uniform) about the facts' COM.
      Lying on its side at the start, upright at the goal.

  - name: plane_sphere_roll
    table: "4.2"
    row: Plane / Sphere / Roll
    object:
      asset: stocs3d:sphere
      fallback: {asset: sphere, pose: {translation: [0.0, 0.0, -0.05]}}
      cloud_resolution_m: 0.004
    environment:
      asset: stocs3d:plane
      fallback: {asset: plane, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.3, 0.3, -0.04], [0.7, 0.8, 0.3]]
    # Rolling without slip: -pi/2 about x while the centre moves r pi / 2 along +y.
    start: [0.5, 0.5, 0.05, 0.0, 0.0, 0.0, 1.0]
    goal: [0.5, 0.5785398, 0.05, -0.70710678, 0.0, 0.0, 0.70710678]
    settle: fallback
    manipulator_contact:
      points: [[0.0, -0.05, 0.0]]
      normals: [[0.0, 1.0, 0.0]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    com: [0.0, 0.0, 0.0]
    inertia: [[0.0001, 0.0, 0.0], [0.0, 0.0001, 0.0], [0.0, 0.0, 0.0001]]
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.05}
    thesis: {points: 2362, outer_iters: 5, index_points: 3.78, time_s: 61.54}
    source: "[cfg] plane_sphere.py (not in the facts)"
    stand_in: >-
      Without the assets folder: a procedural icosphere of radius 5 cm (5120 faces) instead
      of the STOCS-3D sphere.off (960 faces), centred the same way.
    notes: >-
      STOCS-3D uses I = diag(1.667e-4); this uses the solid sphere's 2/5 m r^2 = 1e-4.

  - name: plane_tool_rotate
    table: "4.2"
    row: Plane / Tool / Rotate
    object:
      asset: stocs3d:tool
      fallback: hand_tool
      cloud_resolution_m: 0.0022
    environment:
      asset: stocs3d:plane
      fallback: {asset: plane, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.25, 0.25, -0.04], [0.75, 0.75, 0.25]]
    start: [0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0]
    goal: [0.5, 0.5, 0.0, 0.0, 0.0, 0.7071067811865475, 0.7071067811865477]
    settle: fallback
    manipulator_contact:
      points: [[0.058657, -0.023515, 0.021434], [0.04963, -0.023581, 0.020477],
               [0.051302, -0.022436, 0.025226]]
      normals: [[-0.002766, 0.994898, -0.100851], [-0.006823, 0.999677, 0.024479],
                [-0.006665, 0.899866, -0.436115]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    com: [0.006847133197906481, 0.0009584999360493108, 0.021732596676863]
    inertia: [[0.000602409639, -6.559426e-07, -1.48805851e-05],
              [-6.559426e-07, 0.000602409639, -2.0820214e-06],
              [-1.48805851e-05, -2.0820214e-06, 0.000602409639]]
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.005, d_max: 0.01}
    thesis: {points: 8316, outer_iters: 6, index_points: 4.95, time_s: 135.7}
    source: "[facts] plane_tool"
    stand_in: >-
      Without the assets folder: a procedural clamp-like tool of the scan's size (0.19 x 0.05
      x 0.064 m): two round bars, a head block and a mushroom knob, with plain cylinders and
      boxes where the scan has grips and fillets.
    notes: >-
      Rotated 90 deg about z in place, pushed on a bar's side. Inertia as in the facts
      (STOCS-3D's value, equal diagonal terms, larger than the scan's uniform-density 0.1 kg).

  - name: plane_drug_roll
    table: "4.2"
    row: Plane / Drug / Roll
    object:
      asset: stocs3d:drug
      fallback: {asset: pill_bottle, resolution_m: 0.0024}
      cloud_resolution_m: 0.0023
    environment:
      asset: stocs3d:plane
      fallback: {asset: plane, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.25, 0.25, -0.04], [0.75, 0.75, 0.3]]
    start: [0.511917036, 0.505103254, 0.0228624485, -0.470622799, 0.0154791655, 0.0255993819,
            0.881827229]
    goal: [0.45344041, 0.50510325, 0.0227302, -0.43072239, -0.17579866, -0.32380992,
           0.82384476]
    settle: fallback
    manipulator_contact:
      points: [[0.0, 0.0, 0.1131], [0.02, 0.02, 0.1131], [0.02, -0.02, 0.1131],
               [-0.02, 0.02, 0.1131], [-0.02, -0.02, 0.1131]]
      normals: [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0],
                [0.0, 0.0, -1.0]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    com: [3.5092968510350066e-05, 2.8088078975260474e-05, 0.05299848134874598]
    inertia: [[0.000130501333, -9.8e-11, -1.85493e-07], [-9.8e-11, 0.000130501333, -1.483944e-07],
              [-1.85493e-07, -1.483944e-07, 4.7432e-05]]
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.01}
    thesis: {points: 5533, outer_iters: 13, index_points: 5.67, time_s: 361.72}
    source: >-
      [facts] plane_drug (STOCS-3D label: rotating); the thesis' table puts this row under
      Curve, its text and STOCS-3D on the plane, which is used here
    stand_in: >-
      Without the assets folder: a procedural pill bottle (radius 30.8 mm, 113 mm high, neck
      and cap) lofted from circles where the scan has a label edge and cap ribs.
    notes: The bottle leans on its base rim and is rolled about it (about 60 deg about z).

  - name: curve_koala_pivot
    table: "4.2"
    row: Curve / Koala / Pivot
    object:
      asset: koala
      cloud_resolution_m: 0.00125
    environment:
      asset: stocs3d:fractal
      fallback: {asset: curve_terrain, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.0, 0.0, -0.13], [0.7, 0.75, 0.4]]
    start: [0.40606108, 0.42948159, 0.08353624, -0.85217643, -0.01492536, 0.11038458,
            0.51126341]
    goal: [0.24210417, 0.33033184, 0.08472059, -0.61289434, -0.3736227, -0.62312897,
           0.31060729]
    settle: always
    manipulator_contact:
      points: [[0.05871, -0.001711, 0.060868], [0.054381, 0.003724, 0.045747],
               [0.05753, -0.004312, 0.061971]]
      normals: [[-0.92959988, 0.14932745, 0.33696494], [-0.93911024, -0.14896772, 0.30964589],
                [-0.98456283, 0.16412737, -0.06081311]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    relaxation: {start: 0.1, goal: 0.1}
    oracle: {d_min: 0.001, d_max: 0.1}
    thesis: {points: 67359, outer_iters: 9, index_points: 11.72, time_s: 277.36}
    source: >-
      [cfg] fractal_koala.py: poses (lying koala turned over on the terrain), contact patch
      on its side, tolerances 0.1 and activity threshold 0.1
    stand_in: >-
      The koala mesh is not public: the 0.19 m procedural koala (fused ellipsoids); its side
      lies within about 2 mm of the cfg's contact patch. Without the assets folder the
      terrain is a procedural fractal heightfield (+/- 5 cm over 1 m, seed 3) instead of
      STOCS-3D's fractal.stl x 0.05 (z from -0.125 to 0.072 m). Heights re-settled.
    notes: COM and inertia from the stand-in mesh; the cfg's 0.1 tolerances are kept.

  - name: curve_sphere_roll
    table: "4.2"
    row: Curve / Sphere / Roll
    object:
      asset: stocs3d:sphere
      fallback: {asset: sphere, pose: {translation: [0.0, 0.0, -0.05]}}
      cloud_resolution_m: 0.004
    environment:
      asset: stocs3d:fractal
      fallback: {asset: curve_terrain, pose: {translation: [0.5, 0.5, 0.0]}}
      sdf_resolution_m: 0.005
      bounds: [[0.35, 0.35, -0.13], [0.85, 0.9, 0.3]]
    start: [0.59475669, 0.60783364, 0.04642292, 0.19777694, 0.05059618, -0.19479636, 0.95936369]
    goal: [0.57104589, 0.67230184, 0.04346168, -0.49339478, -0.10207841, -0.2031973, 0.83955492]
    settle: fallback
    manipulator_contact:
      points: [[0.0, -0.05, 0.0]]
      normals: [[0.0, 1.0, 0.0]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    com: [0.0, 0.0, 0.0]
    inertia: [[0.0001, 0.0, 0.0], [0.0, 0.0001, 0.0], [0.0, 0.0, 0.0001]]
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    oracle: {d_min: 0.001, d_max: 0.1}
    # STOCS-3D cfg/fractal_sphere.py's 0.1: the facts' start cannot be held at rest by the
    # finger and one terrain point (3e-3 N m short, benchmarks/stocs_rest_lp.py).
    relaxation: {start: 0.1, goal: 0.1}
    # Proximal term: without it IPOPT turns the sphere's index points away from the terrain
    # and sinks the rest of it (BENCHMARKS.md).
    proximal_weight: 10.0
    thesis: {points: 2362, outer_iters: 4, index_points: 7.16, time_s: 89.73}
    source: "[facts] fractal_sphere (STOCS-3D label: pivoting)"
    stand_in: >-
      Without the assets folder: a procedural icosphere (r = 5 cm) and a procedural fractal
      heightfield (+/- 5 cm over 1 m, seed 3) for STOCS-3D's fractal.stl x 0.05; start and
      goal heights re-settled onto it.
    notes: >-
      The facts reuse the cube's corner inertia for the sphere; this uses the solid
      sphere's 2/5 m r^2 = 1e-4 kg m^2. The facts' COM (1e-19 m) is written as 0.

  - name: sofa_pillow
    table: "4.2"
    row: Sofa / Pillow
    object:
      asset: pillow
      cloud_resolution_m: 0.003
    environment:
      asset: sofa
      sdf_resolution_m: 0.005
      bounds: [[-0.52, -0.2, 0.1], [0.02, 0.3, 0.6]]
    # From lying on the left cushion, 1 cm off the backrest (y = -0.15), to standing turned
    # 110 deg about +x with its top against the backrest.
    start: [-0.25, -0.04, 0.2396, 0.0, 0.0, 0.0, 1.0]
    goal: [-0.25, -0.0958, 0.294, 0.819152, 0.0, 0.0, 0.573576]
    settle: always
    manipulator_contact:
      points: [[-0.03, 0.098, 0.0], [0.03, 0.098, 0.0], [0.0, 0.098, 0.0]]
      normals: [[0.0, -1.0, 0.0], [0.0, -1.0, 0.0], [0.0, -1.0, 0.0]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    knots: 11
    dt: 0.1
    dynamics: quasi_dynamic
    relaxation: {start: 0.01, goal: 0.01}
    oracle: {d_min: 0.001, d_max: 0.03}
    thesis: {points: 13316, outer_iters: 7, index_points: 10.19, time_s: 424.5}
    source: >-
      [cfg] sofa_pillow.py for N, mass, tolerances 1e-2 and the activity threshold 0.03; the
      table's row is misaligned in the extraction (environment Sofa, object Pillow, no task)
    stand_in: >-
      Neither mesh is public: a puffy 0.2 x 0.2 x 0.08 m cushion with a tufted centre and a
      sharp seam, and a box-built sofa (seat at 0.2 m with two cushions and a groove,
      backrest 0.6 m, arms); the task (pivoting the pillow up against the backrest, pushed at
      its front seam) replaces the cfg's poses, which fit the original meshes only.
    notes: COM and inertia from the stand-in mesh.

  - name: shelf_basket_push
    table: "4.2"
    row: Shelf / Basket / Push
    object:
      asset: basket
      cloud_resolution_m: 0.0028
    environment:
      asset: shelf_wide
      pose: {translation: [0.45, 0.2, -0.018]}
      sdf_resolution_m: 0.005
      bounds: [[-0.01, 0.02, -0.03], [0.9, 0.38, 0.32]]
    # Pushed 20.5 cm along -x on the bottom board, stopping 1.2 cm from the left side.
    start: [0.42, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0]
    goal: [0.215, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0]
    settle: always
    manipulator_contact:
      points: [[0.18, 0.00357, 0.194578], [0.18, -0.029486, 0.207426], [0.18, 0.017565, 0.199255]]
      normals: [[-0.999863, 0.01645, -0.001655], [-0.998074, 0.025674, 0.056467],
                [-0.999408, 0.002095, -0.034339]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    knots: 6
    dt: 0.1
    dynamics: quasi_dynamic
    relaxation: {start: 0.01, goal: 0.01}
    oracle: {d_min: 0.001, d_max: 0.03}
    # Proximal term, for time: fewer outer iterations here; on every task it solves fewer
    # (BENCHMARKS.md).
    proximal_weight: 10.0
    thesis: {points: 71961, outer_iters: 3, index_points: 13.11, time_s: 42.86}
    source: >-
      [cfg] shelf_basket.py: N = 6, push along -x by about 0.2 m, contact patch at the top of
      the basket's +x wall (x moved onto our wall), tolerances 1e-2, activity threshold 0.03
    stand_in: >-
      Neither mesh is public: an open 0.36 x 0.25 x 0.215 m basket with 5 mm walls, two rows
      of windows and end handle slots (a woven basket has many more, smaller openings), on
      the bottom board of a 0.9 x 0.35 x 0.6 m procedural shelf (top at z = 0).
    notes: COM and inertia from the stand-in mesh.

  - name: plate_plate_slide
    table: "4.2"
    row: Plate / Plate / Slide
    object:
      asset: dish
      cloud_resolution_m: 0.00108
    environment:
      asset: dish
      pose: {translation: [0.15, 0.15, 0.0]}
      sdf_resolution_m: 0.002
      bounds: [[0.0, 0.0, -0.02], [0.3, 0.3, 0.12]]
    # From tilted 5.7 deg on the lower plate, 1.8 cm off-centre, to nested in it.
    start: [0.15, 0.132, 0.02, -0.04944309, -0.00583609, -0.01, 0.99870983]
    goal: [0.15, 0.15, 0.007, 0.0, 0.0, 0.0, 1.0]
    settle: always
    manipulator_contact:
      points: [[0.0, -0.1, 0.0205], [-0.02, -0.09798, 0.0205], [0.02, -0.09798, 0.0205]]
      normals: [[0.0, 0.9684, 0.2496], [0.1937, 0.9488, 0.2496], [-0.1937, 0.9488, 0.2496]]
    mu_env: 1.0
    mu_mnp: 1.0
    mass: 0.1
    knots: 6
    dt: 0.1
    dynamics: quasi_dynamic
    relaxation: {start: 0.005, goal: 0.005}
    oracle: {d_min: 0.005, d_max: 0.04}
    thesis: {points: 67283, outer_iters: 3, index_points: 26.61, time_s: 116.6}
    source: >-
      [cfg] plate_plate.py: N = 6, 2 mm grid, start orientation, a +1.8 cm slide that drops
      the plate into the one below, rim contact patch, tolerances 5e-3, thresholds 0.04 / 5e-3
    stand_in: >-
      Neither mesh is public: a revolved 0.2 m dinner plate (foot ring, well, sloped rim,
      3 mm thick) slides into a second copy of itself; cloud at 1.08 mm for ~67k points.
    notes: COM and inertia from the stand-in mesh.
