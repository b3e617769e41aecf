"""The kernels the node's warm-up retimes compile, each with the seconds it took to compile
on an empty numba cache and its argument types: what compile_ahead.compile_in_two shares
between two processes. Written by `python -m totp_ros.compile_ahead --record-signatures`;
test_compile_ahead fails when the warm-up needs another kernel or type.
"""

KERNELS = (
    ('placed_ramps', 3.37, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64, float64,)',
    )),
    ('piece_samples', 2.33, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64, float64, int64, float64[::1], '
        'float64[::1], float64,)',
    )),
    ('ramped_states', 2.06, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64, float64, float64[:, :, ::1],)',
    )),
    ('segment_elapsed_kernel', 1.65, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64, float64, int64, float64[::1], float64[::1], float64,)',
    )),
    ('blend_derivatives', 1.32, (
        '(float64[::1], float64[::1], float64[:, ::1], float64[:, ::1], float64[::1], int64[::1], '
        'float64, int64, int64, int64,)',
    )),
    ('blend_third_derivative_bounds', 1.21, (
        '(float64[::1], float64[::1], float64[:, ::1], float64[::1], int64[::1], float64, '
        'float64, int64, float64[::1], float64[::1],)',
    )),
    ('piece_kinematic_ratios', 1.16, (
        '(float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1], float64[:, '
        '::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], float64[::1],)',
    )),
    ('line_intercepts', 1.14, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], boolean[:, ::1],)',
    )),
    ('douglas_peucker', 1.11, (
        '(float64[:, ::1], float64,)',
    )),
    ('segment_bends', 0.93, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], '
        'float64,)',
    )),
    ('one_sided_rows', 0.89, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[:, ::1], float64, float64,)',
    )),
    ('profile_motion_kernel', 0.88, (
        '(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64,)',
    )),
    ('quintic_acceleration_strays', 0.67, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, :, ::1], '
        'float64[:, ::1],)',
    )),
    ('segment_rows', 0.65, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64[:, ::1], '
        'float64[:, ::1], float64[:, ::1], float64, float64,)',
    )),
    ('bent_segment_gammas', 0.61, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1], float64[::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('largest_feasible_lines', 0.61, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], int64[::1], '
        'float64[::1], int64, int64, float64[::1],)',
    )),
    ('sampled_range', 0.54, (
        '(float64[:, :, ::1],)',
    )),
    ('segment_advance_kernel', 0.45, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64,)',
    )),
    ('acceleration_jumps', 0.44, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64, float64, float64,)',
    )),
    ('quintic_deviations', 0.39, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, :, ::1], '
        'float64[:, ::1], float64[:, ::1], float64[::1],)',
    )),
    ('cubic_derivatives', 0.39, (
        '(float64[::1], float64[:, :, ::1], float64[::1],)',
    )),
    ('quintic_peak_accelerations', 0.37, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1],)',
    )),
    ('worst_per_segment', 0.37, (
        '(float64[:, :, ::1], int64[::1], int64,)',
    )),
    ('velocity_limit_curve', 0.36, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('grid_point_efforts', 0.32, (
        '(float64[:, :, ::1], boolean[:, ::1], int64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64[::1], float64[::1, :], float64[::1, '
        ':], float64[::1, :],)',
    )),
    ('line_slopes', 0.28, (
        '(float64[:, ::1], float64[:, ::1],)',
    )),
    ('one_per_run', 0.27, (
        '(float64[::1], boolean[::1], float64,)',
    )),
    ('piece_effort_ratios', 0.25, (
        '(float64[:, :, ::1], float64[:, :, ::1], float64[::1], float64[::1], int64[:, ::1], '
        'float64[::1],)',
    )),
    ('largest_changes', 0.23, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], '
        'float64[::1],)',
    )),
    ('backward_pass', 0.23, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64,)',
    )),
    ('time_derivatives', 0.19, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1],)',
    )),
    ('smoothstep_inverse', 0.18, (
        '(float64[::1], int64,)',
    )),
    ('forward_pass', 0.18, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64, float64,)',
    )),
)
