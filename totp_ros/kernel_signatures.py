"""The kernels the node's warm-up retimes compile (KERNELS) and those the every-kind warm-up
adds (EVERY_KIND_KERNELS), each with the seconds it took to compile on an empty numba cache
and its argument types: what compile_ahead.compile_in_two shares between two processes.
Written by `python -m totp_ros.compile_ahead --record-signatures`; test_compile_ahead fails
when a warm-up needs another kernel or type.
"""

KERNELS = (
    ('placed_ramps', 2.49, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64, float64,)',
    )),
    ('piece_samples', 2.40, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64, float64, int64, float64[::1], '
        'float64[::1], float64,)',
    )),
    ('ramped_states', 1.44, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64, float64, float64[:, :, ::1],)',
    )),
    ('segment_bends', 1.39, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], '
        'float64,)',
    )),
    ('one_sided_rows', 1.16, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[:, ::1], float64, float64,)',
    )),
    ('blend_derivatives', 1.14, (
        '(float64[::1], float64[::1], float64[:, ::1], float64[:, ::1], float64[::1], int64[::1], '
        'float64, int64, int64, int64,)',
    )),
    ('line_intercepts', 1.14, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], boolean[:, ::1],)',
    )),
    ('segment_elapsed_kernel', 1.12, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64, float64, int64, float64[::1], float64[::1], float64,)',
    )),
    ('piece_kinematic_ratios', 1.00, (
        '(float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1], float64[:, '
        '::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], float64[::1],)',
    )),
    ('blend_third_derivative_bounds', 0.93, (
        '(float64[::1], float64[::1], float64[:, ::1], float64[::1], int64[::1], float64, '
        'float64, int64, float64[::1], float64[::1],)',
    )),
    ('douglas_peucker', 0.90, (
        '(float64[:, ::1], float64,)',
    )),
    ('segment_rows', 0.83, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64[:, ::1], '
        'float64[:, ::1], float64[:, ::1], float64, float64,)',
    )),
    ('profile_motion_kernel', 0.74, (
        '(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64,)',
    )),
    ('largest_feasible_lines', 0.73, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], int64[::1], '
        'float64[::1], int64, int64, float64[::1],)',
    )),
    ('bent_segment_gammas', 0.57, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1], float64[::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('quintic_acceleration_strays', 0.53, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, :, ::1], '
        'float64[:, ::1],)',
    )),
    ('quintic_deviations', 0.41, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, :, ::1], '
        'float64[:, ::1], float64[:, ::1], float64[::1],)',
    )),
    ('sampled_range', 0.39, (
        '(float64[:, :, ::1],)',
    )),
    ('segment_advance_kernel', 0.39, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64,)',
    )),
    ('acceleration_jumps', 0.39, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64, float64, float64,)',
    )),
    ('one_per_run', 0.38, (
        '(float64[::1], boolean[::1], float64,)',
    )),
    ('quintic_peak_accelerations', 0.35, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1],)',
    )),
    ('velocity_limit_curve', 0.33, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('worst_per_segment', 0.32, (
        '(float64[:, :, ::1], int64[::1], int64,)',
    )),
    ('line_slopes', 0.30, (
        '(float64[:, ::1], float64[:, ::1],)',
    )),
    ('backward_pass', 0.30, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64,)',
    )),
    ('cubic_derivatives', 0.29, (
        '(float64[::1], float64[:, :, ::1], float64[::1],)',
    )),
    ('grid_point_efforts', 0.26, (
        '(float64[:, :, ::1], boolean[:, ::1], int64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64[::1], float64[::1, :], float64[::1, '
        ':], float64[::1, :],)',
    )),
    ('forward_pass', 0.24, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64, float64,)',
    )),
    ('largest_changes', 0.22, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], '
        'float64[::1],)',
    )),
    ('piece_effort_ratios', 0.19, (
        '(float64[:, :, ::1], float64[:, :, ::1], float64[::1], float64[::1], int64[:, ::1], '
        'float64[::1],)',
    )),
    ('time_derivatives', 0.18, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1],)',
    )),
    ('smoothstep_inverse', 0.13, (
        '(float64[::1], int64,)',
    )),
)

EVERY_KIND_KERNELS = (
    ('chain_frame_motion', 2.18, (
        '(int64[::1], int64[::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1], int64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, '
        '::1],)',
    )),
    ('mehrotra_step', 1.55, (
        '(int64[::1], int64[::1], float64[::1], int64[::1], float64[::1], float64[:, ::1], '
        'float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64,)',
    )),
    ('tightest_slacks', 0.96, (
        '(int64[::1], boolean[::1], float64[::1], boolean[::1],)',
    )),
    ('csr_rows', 0.71, (
        '(int32[::1], int32[::1], float64[::1], int64[::1],)',
        '(int64[::1], int64[::1], float64[::1], int64[::1],)',
    )),
    ('summed_csr_rows', 0.69, (
        '(int64[::1], int64[::1], float64[::1],)',
    )),
    ('equal_rows', 0.67, (
        '(int32[::1], int32[::1], int64[::1],)',
    )),
    ('slack_sums', 0.52, (
        '(int64[::1], float64[::1], float64[::1], int64,)',
    )),
    ('cubic_position_after', 0.51, (
        '(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], int64,)',
    )),
    ('segment_rows_at', 0.32, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[:, ::1], float64[::1], int64[::1], float64, float64,)',
    )),
    ('lines_at', 0.27, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], int64[::1], float64[:, ::1], '
        'float64[:, ::1], boolean[:, ::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('interior_residuals', 0.27, (
        '(int64[::1], int64[::1], float64[::1], int64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64[::1],)',
    )),
    ('banded_normal_matrix', 0.26, (
        '(int64[::1], int64[::1], float64[::1], float64[::1], int64, int64,)',
    )),
    ('tangent_rows', 0.24, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1],)',
    )),
    ('banded_cholesky_solve', 0.22, (
        '(float64[:, ::1], float64[::1],)',
    )),
    ('slack_products', 0.21, (
        '(int64[::1], int64[::1], float64[::1], int64[::1], float64[::1], float64[::1],)',
    )),
    ('banded_cholesky', 0.19, (
        '(float64[:, ::1],)',
    )),
    ('transposed_product', 0.14, (
        '(int64[::1], int64[::1], float64[::1], float64[::1], int64,)',
    )),
)
