<?xml version="1.0" encoding="utf-8"?>
<!--
  lwr3.urdf : "DLR-LWR-III-like" 7-DoF arm (kinematics and inertials of the KUKA LWR 4/4+,
  the commercial version of the DLR LWR-III), built-in model of safereflex.

  Rigid-body part only. Elastic-joint drive parameters (gear ratio, motor inertia B,
  joint stiffness K, damping D, friction) are in lwr3.drive.toml next to this file.

  Units: SI (m, kg, kg m^2, rad, rad/s, N m). Inertia tensors are about the link COM,
  expressed in the link frame (all joint rpy are zero, so every link frame is parallel
  to the base frame at q = 0). Gravity is expected along -z of lwr3_base.

  IMPORTANT: this is NOT an official DLR or KUKA model. No public source gives DLR LWR-III
  link inertials; the numbers below are assembled from public KUKA LWR 4 sources.
  The numbers come from the project's facts note (lwr-facts.md / lwr-facts.json), which
  records where each came from; no third-party file was copied.

  Joint friction/damping are deliberately not given as URDF <dynamics> tags.

  COLLISION: a plausible envelope for contact localisation, not CAD data         [OUR CHOICE]
    links 1-4: a cylinder from the link's joint to the next (radius 0.065 m on links 1-2,
    0.06 m on 3-4) capped by a sphere of the same radius at the next joint (its housing);
    link 5: a cylinder of radius 0.055 m up to 0.13 m; link 6: the wrist, a sphere of
    radius 0.06 m at the wrist centre; link 7: the flange, a cylinder of radius 0.04 m,
    0.04 m long, below the flange face. The LWR 4's links are about 0.12-0.14 m across.

  Source codes (as in lwr-facts.md section 1):
    PAPER : De Luca, Albu-Schaeffer, Haddadin, Hirzinger, "Collision detection and safe
            reaction with the DLR-III lightweight manipulator arm", IROS 2006.
    CEP   : CentroEPiaggio/kuka-lwr, lwr_description/model/kuka_lwr.urdf.xacro @00915b55
            (KUKA LWR 4+ joint origins/axes and datasheet limits).
    ISIR  : kuka-isir/rtt_lwr, lwr_description/urdf/lwr.urdf.xacro @03efaf0e
            (CAD-derived masses / COMs / inertia tensors).
    GAZ16 : Gaz, Flacco, De Luca, ICRA 2016, "Extracting feasible robot parameters from
            dynamic coefficients using nonlinear optimization methods" (as transcribed in
            kjyv/FloBaRoID model/kuka_lwr4_gaz.urdf @1aad0837); masses and COMs consistent
            with KUKA's own LWR 4 dynamic model.
    JUB   : Jubien, Gautier, Janot, IFAC WC 2014 (via ISIR-SYROCO/kukaKDL); used here only
            as a cross-check (ZZ7R) and in the drive file.
  Tags: [SOURCED:X] number taken from source X;
        [DERIVED] computed from sourced numbers (frame change only, no new information);
        [OUR CHOICE] modelling assumption made for safereflex.

  KINEMATICS
    Joint origins, parent frame to child frame, pure translations along z, rpy = 0:
      base->J1 0.11, J1->J2 0.2005, J2->J3 0.20, J3->J4 0.20, J4->J5 0.20, J5->J6 0.19,
      J6->J7 0.078 m                                                       [SOURCED:CEP]
      (J7 sits 0.078 m above the wrist centre, i.e. the lwr3_link_7 frame IS the flange
      frame, exactly as in CEP. Equivalent standard DH: d = 0.3105, 0, 0.4, 0, 0.39, 0, 0.078,
      alpha = +90, -90, -90, +90, +90, -90, 0 deg, a = 0.)
    lwr3_flange_joint: fixed, identity transform (origin 0 0 0) from lwr3_link_7; it only
      gives the flange a name                                               [OUR CHOICE]
    Axes: J1 +z, J2 -y, J3 +z, J4 +y, J5 +z, J6 -y, J7 +z             [SOURCED:CEP, = ISIR]
      (RCPRG's older model flips J2/J4/J6; this file follows CEP/ISIR/DH.)
    q = 0 is the arm stretched straight up; flange at (0, 0, 1.1785) m.       [DERIVED]
    Checked: flange at theta_in  = [60 31 -78 23 158 -15 -15] deg = (-0.059, -0.422, 1.048) m,
             flange at theta_fin = [60 65 -78 53 158 -15 -15] deg = ( 0.006, -0.691, 0.679) m,
             as in lwr-facts section 2 (the paper's move down and outward).

  LIMITS
    position: +-170, +-120, +-170, +-120, +-170, +-120, +-170 deg  [SOURCED:CEP (KUKA LWR 4+)]
    velocity: 110, 110, 128, 128, 204, 184, 184 deg/s               [SOURCED:CEP (KUKA LWR 4+)]
              (PAPER only says "> 100 deg/s" for the DLR-III)
    effort:   180, 180, 80, 80, 30, 30, 30 N m                       [SOURCED:PAPER (DLR-III)]
    Written in rad and rad/s (deg * pi/180), rounded to 6 decimals.

  INERTIALS (mass kg; COM m in the link frame; inertia kg m^2 about the COM)
    lwr3_base   mass 1.21032, COM, tensor                                  [SOURCED:ISIR]
                (dynamically irrelevant for a fixed base)
    lwr3_link_1 mass 2.3034                                                [SOURCED:ISIR]
                (GAZ16 cannot identify m1: link 1 only turns about the vertical axis)
                COM (0, 0.023327, 0.110146): ISIR COM (0, 0.023327, 0.118146) moved from the
                ISIR link-1 frame (0.102 m above the base) to ours (0.110 m)     [DERIVED]
                tensor = ISIR link-1 tensor / 10 (the ISIR value is exactly 10x the mirror
                link 3, a probable typo)                          [OUR CHOICE, per lwr-facts 7.4]
    lwr3_link_2..7 masses 4.29968, 3.65853, 2.38467, 1.70356, 0.400071, 0.650144  [SOURCED:GAZ16]
                COMs: GAZ16 COMs (given in standard DH frames, frame 7 at the wrist
                centre) transformed into these link frames (fixed rotation of 0/+-90 deg
                about x plus a shift along z)                     [DERIVED; = lwr-facts 4.4]
    lwr3_link_2..5 tensors: ISIR CAD tensors, unchanged                   [SOURCED:ISIR]
                ISIR and CEP link frames have zero rpy, so both are parallel to the base at
                q = 0 and differ only by a shift along z, which does not change a tensor
                about the COM. Not rescaled to the (heavier) GAZ16 masses     [OUR CHOICE]
                (GAZ16 tensors themselves are not physically valid, see lwr-facts 4.1).
    lwr3_link_6 tensor: solid cylinder, mass 0.400071, radius 0.05 m, length 0.10 m,
                axis along y (the joint-6 axis)                               [OUR CHOICE]
                (ISIR link 6 tensor is implausibly large, GAZ16 is not valid.)
    lwr3_link_7 tensor: solid cylinder, mass 0.650144, radius 0.04 m, length 0.05 m
                (the size of CEP's link-7 collision cylinder), axis along z  [OUR CHOICE]
                Note: this gives Izz about the J7 axis = 5.2e-4 kg m^2, about 4x the
                identified 1.2e-4 (JUB ZZ7R, GAZ16). Deliberate: physically plausible for
                the part, and it slows the very fast wrist-end link mode (about 0.7 kHz
                with lwr3.drive.toml instead of 1.5-1.8 kHz, lwr-facts 5).
    Total mass: 16.610 kg including the base (15.400 kg for links 1-7)  [DERIVED]
      (PAPER gives 13.5 kg for the DLR-III, the KUKA LWR 4 is about 16 kg; the masses were not
      scaled down, to keep the GAZ16 gravity model, which JUB confirms to about 2%.)
    Each tensor was checked numerically: symmetric, positive definite, principal moments
    satisfy the triangle inequality. Smallest eigenvalue / worst margin
    min(I1+I2-I3, ...) in kg m^2:
      lwr3_base    min eig 2.626e-02   triangle margin 2.363e-02
      lwr3_link_1  min eig 3.544e-03   triangle margin 2.943e-03
      lwr3_link_2  min eig 3.747e-03   triangle margin 3.349e-03
      lwr3_link_3  min eig 3.544e-03   triangle margin 2.943e-03
      lwr3_link_4  min eig 3.747e-03   triangle margin 3.349e-03
      lwr3_link_5  min eig 2.404e-03   triangle margin 1.885e-03
      lwr3_link_6  min eig 5.001e-04   triangle margin 5.001e-04
      lwr3_link_7  min eig 3.955e-04   triangle margin 2.709e-04
    No tensor needed fixing.

  GRAVITY CHECK (torques the joints must supply, g = 9.81 m/s^2 along -z, N m)
    computed from this file (numpy, and pinocchio 4.1 computeGeneralizedGravity):
      posture     tau1    tau2     tau3    tau4    tau5    tau6    tau7
      theta_in    0.000  -23.246   2.553  -2.944  -0.195  -0.043  -0.002
      theta_fin   0.000  -37.421   9.394  -2.890  -0.275  -0.113  -0.004
      q2 = 90deg  0.000  -47.278  -0.404  13.367  -0.409  -0.281  -0.009
    lwr-facts 4.4, GAZ16 column: theta_in tau2 -23.2, tau3 2.55, tau4 -2.94;
      theta_fin tau2 -37.4, tau3 9.39, tau4 -2.89; q2 = 90deg tau2 -47.3, tau4 13.4.
      (Identical because gravity depends only on masses and COMs of links 2-7, which are GAZ16.)
-->
<robot name="lwr3">

  <link name="lwr3_base">
    <inertial>
      <origin xyz="-0.000638 5e-6 0.048229" rpy="0 0 0"/>
      <mass value="1.21032"/>
      <inertia ixx="0.02625606" ixy="-5.275495e-7" ixz="3.779402e-5" iyy="0.02807246" iyz="-2.569725e-7" izz="0.03069983"/>
    </inertial>
  </link>

  <joint name="lwr3_joint_1" type="revolute">
    <parent link="lwr3_base"/>
    <child link="lwr3_link_1"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.919862" effort="180"/>
  </joint>

  <link name="lwr3_link_1">
    <inertial>
      <origin xyz="0 0.023327 0.110146" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.01560812" ixy="5.97e-9" ixz="-1.65e-8" iyy="0.01534675" iyz="0.003191689" izz="0.004407361"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.10025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2005"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2005" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
  </link>

  <joint name="lwr3_joint_2" type="revolute">
    <parent link="lwr3_link_1"/>
    <child link="lwr3_link_2"/>
    <origin xyz="0 0 0.2005" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="1.919862" effort="180"/>
  </joint>

  <link name="lwr3_link_2">
    <inertial>
      <origin xyz="0.000328 -0.004113 0.082365" rpy="0 0 0"/>
      <mass value="4.29968"/>
      <inertia ixx="0.01423485" ixy="-3.74e-8" ixz="1.71e-7" iyy="0.014132" iyz="0.002280903" izz="0.004247922"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
  </link>

  <joint name="lwr3_joint_3" type="revolute">
    <parent link="lwr3_link_2"/>
    <child link="lwr3_link_3"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="2.234021" effort="80"/>
  </joint>

  <link name="lwr3_link_3">
    <inertial>
      <origin xyz="0.000259 -0.0001 0.086257" rpy="0 0 0"/>
      <mass value="3.65853"/>
      <inertia ixx="0.0156098" ixy="4.75e-8" ixz="1.18e-7" iyy="0.01534769" iyz="-0.003192159" izz="0.004407143"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>

  <joint name="lwr3_joint_4" type="revolute">
    <parent link="lwr3_link_3"/>
    <child link="lwr3_link_4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="2.234021" effort="80"/>
  </joint>

  <link name="lwr3_link_4">
    <inertial>
      <origin xyz="-0.001465 -4.6e-5 0.148581" rpy="0 0 0"/>
      <mass value="2.38467"/>
      <inertia ixx="0.01423366" ixy="-5.89e-8" ixz="-1.57e-7" iyy="0.01413155" iyz="-0.002280563" izz="0.004248168"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>

  <joint name="lwr3_joint_5" type="revolute">
    <parent link="lwr3_link_4"/>
    <child link="lwr3_link_5"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="3.560472" effort="30"/>
  </joint>

  <link name="lwr3_link_5">
    <inertial>
      <origin xyz="-0.000379 0.010126 0.134647" rpy="0 0 0"/>
      <mass value="1.70356"/>
      <inertia ixx="0.008808066" ixy="1.23e-7" ixz="-5.67e-8" iyy="0.008135201" iyz="0.002614435" izz="0.003597123"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.065" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.13"/></geometry>
    </collision>
  </link>

  <joint name="lwr3_joint_6" type="revolute">
    <parent link="lwr3_link_5"/>
    <child link="lwr3_link_6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="3.211406" effort="30"/>
  </joint>

  <link name="lwr3_link_6">
    <inertial>
      <origin xyz="0.002074 0.058618 -0.0448" rpy="0 0 0"/>
      <mass value="0.400071"/>
      <inertia ixx="0.0005834373" ixy="0" ixz="0" iyy="0.0005000891" iyz="0" izz="0.0005834373"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>

  <joint name="lwr3_joint_7" type="revolute">
    <parent link="lwr3_link_6"/>
    <child link="lwr3_link_7"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="3.211406" effort="30"/>
  </joint>

  <link name="lwr3_link_7">
    <inertial>
      <origin xyz="-0.00046 0.001479 -0.006439" rpy="0 0 0"/>
      <mass value="0.650144"/>
      <inertia ixx="0.0003955043" ixy="0" ixz="0" iyy="0.0003955043" iyz="0" izz="0.0005201152"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.04"/></geometry>
    </collision>
  </link>

  <joint name="lwr3_flange_joint" type="fixed">
    <parent link="lwr3_link_7"/>
    <child link="lwr3_flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="lwr3_flange"/>

</robot>
