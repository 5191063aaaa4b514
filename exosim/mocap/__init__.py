"""Motion capture: trials in and out (C3D, TRC, MCAP, MOT), marker gaps, inverse kinematics.

Everything inside is SI: marker positions in metres, joint angles in radians, NaN for
occluded markers.

The package imports none of its modules: import them by name (`exosim.mocap.io`'s
`read_trial`, `exosim.mocap.opensim_files`' `read_mot`, `exosim.mocap.ik`'s `MarkerIK`,
...), so that reading a `.mot` file does not load MuJoCo's inverse kinematics, MCAP and
SciPy's filters with the others.
"""
