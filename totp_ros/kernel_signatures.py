"""The kernels the node's warm-up retimes compile (KERNELS) and those the every-kind warm-up
adds (EVERY_KIND_KERNELS), each with the seconds it took to compile on an empty numba cache
and its argument types: what compile_ahead.compile_in_two shares between two processes.
Written by `python -m totp_ros.compile_ahead --record-signatures`; test_compile_ahead fails
when a warm-up needs another kernel or type.
"""

KERNELS = (
    ('placed_ramps', 2.79, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64, float64,)',
    )),
    ('piece_samples', 2.19, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64, float64, int64, float64[::1], '
        'float64[::1], float64,)',
    )),
    ('ramped_states', 1.82, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64, float64, float64[:, :, ::1],)',
    )),
    ('line_intercepts', 1.17, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], boolean[:, ::1],)',
    )),
    ('segment_elapsed_kernel', 1.16, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64, float64, int64, float64[::1], float64[::1], float64,)',
    )),
    ('segment_bends', 1.15, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], '
        'float64,)',
    )),
    ('blend_derivatives', 1.10, (
        '(float64[::1], float64[::1], float64[:, ::1], float64[:, ::1], float64[::1], int64[::1], '
        'float64, int64, int64, int64,)',
    )),
    ('piece_kinematic_ratios', 1.08, (
        '(float64[:, :, ::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1], float64[:, '
        '::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], float64[::1],)',
    )),
    ('one_sided_rows', 0.94, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[:, ::1], float64, float64,)',
    )),
    ('blend_third_derivative_bounds', 0.89, (
        '(float64[::1], float64[::1], float64[:, ::1], float64[::1], int64[::1], float64, '
        'float64, int64, float64[::1], float64[::1],)',
    )),
    ('profile_motion_kernel', 0.88, (
        '(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64,)',
    )),
    ('douglas_peucker', 0.87, (
        '(float64[:, ::1], float64,)',
    )),
    ('quintic_acceleration_strays', 0.73, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, :, ::1], '
        'float64[:, ::1],)',
    )),
    ('bent_segment_gammas', 0.71, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1], float64[::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('segment_rows', 0.62, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64[:, ::1], '
        'float64[:, ::1], float64[:, ::1], float64, float64,)',
    )),
    ('largest_feasible_lines', 0.61, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], int64[::1], '
        'float64[::1], int64, int64, float64[::1],)',
    )),
    ('sampled_range', 0.54, (
        '(float64[:, :, ::1],)',
    )),
    ('acceleration_jumps', 0.46, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64, float64, float64,)',
    )),
    ('quintic_deviations', 0.46, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, :, ::1], '
        'float64[:, ::1], float64[:, ::1], float64[::1],)',
    )),
    ('segment_advance_kernel', 0.45, (
        '(int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64,)',
    )),
    ('cubic_derivatives', 0.41, (
        '(float64[::1], float64[:, :, ::1], float64[::1],)',
    )),
    ('quintic_peak_accelerations', 0.41, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1],)',
    )),
    ('velocity_limit_curve', 0.37, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('worst_per_segment', 0.32, (
        '(float64[:, :, ::1], int64[::1], int64,)',
    )),
    ('grid_point_efforts', 0.31, (
        '(float64[:, :, ::1], boolean[:, ::1], int64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64[::1], float64[::1, :], float64[::1, '
        ':], float64[::1, :],)',
    )),
    ('line_slopes', 0.30, (
        '(float64[:, ::1], float64[:, ::1],)',
    )),
    ('one_per_run', 0.29, (
        '(float64[::1], boolean[::1], float64,)',
    )),
    ('largest_changes', 0.28, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], '
        'float64[::1],)',
    )),
    ('piece_effort_ratios', 0.27, (
        '(float64[:, :, ::1], float64[:, :, ::1], float64[::1], float64[::1], int64[:, ::1], '
        'float64[::1],)',
    )),
    ('backward_pass', 0.23, (
        '(float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64,)',
    )),
    ('time_derivatives', 0.22, (
        '(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1],)',
    )),
    ('forward_pass', 0.21, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64, float64,)',
    )),
    ('smoothstep_inverse', 0.13, (
        '(float64[::1], int64,)',
    )),
)

EVERY_KIND_KERNELS = (
    ('chain_frame_motion', 2.42, (
        '(int64[::1], int64[::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[::1], int64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, '
        '::1],)',
    )),
    ('mehrotra_step', 1.76, (
        '(int64[::1], int64[::1], float64[::1], int64[::1], float64[::1], float64[:, ::1], '
        'float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64,)',
    )),
    ('link_stray_spans', 0.88, (
        '(float64[:, :, ::1], float64[:, :, ::1], float64[:, :, ::1], float64[:, :, ::1], '
        'float64[:, :, ::1], float64[:, :, ::1],)',
    )),
    ('tightest_slacks', 0.76, (
        '(int64[::1], boolean[::1], float64[::1], boolean[::1],)',
    )),
    ('summed_csr_rows', 0.65, (
        '(int64[::1], int64[::1], float64[::1],)',
    )),
    ('equal_rows', 0.65, (
        '(int32[::1], int32[::1], int64[::1],)',
    )),
    ('cubic_position_after', 0.52, (
        '(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], int64,)',
    )),
    ('csr_rows', 0.47, (
        '(int32[::1], int32[::1], float64[::1], int64[::1],)',
        '(int64[::1], int64[::1], float64[::1], int64[::1],)',
    )),
    ('interior_residuals', 0.45, (
        '(int64[::1], int64[::1], float64[::1], int64[::1], float64[::1], float64[::1], '
        'float64[::1], float64[::1], float64[::1], float64[::1],)',
    )),
    ('slack_sums', 0.42, (
        '(int64[::1], float64[::1], float64[::1], int64,)',
    )),
    ('slack_products', 0.26, (
        '(int64[::1], int64[::1], float64[::1], int64[::1], float64[::1], float64[::1],)',
    )),
    ('banded_cholesky_solve', 0.25, (
        '(float64[:, ::1], float64[::1],)',
    )),
    ('banded_cholesky', 0.24, (
        '(float64[:, ::1],)',
    )),
    ('tangent_rows', 0.23, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1],)',
    )),
    ('lines_at', 0.22, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], int64[::1], float64[:, ::1], '
        'float64[:, ::1], boolean[:, ::1], float64[:, ::1], float64[:, ::1],)',
    )),
    ('segment_rows_at', 0.21, (
        '(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], '
        'float64[:, ::1], float64[::1], int64[::1], float64, float64,)',
    )),
    ('banded_normal_matrix', 0.20, (
        '(int64[::1], int64[::1], float64[::1], float64[::1], int64, int64,)',
    )),
    ('transposed_product', 0.18, (
        '(int64[::1], int64[::1], float64[::1], float64[::1], int64,)',
    )),
)
