"""Type stub of the compiled C++ core (cpp_core/bindings)."""
from enum import Enum
from typing import Tuple

import numpy as np

__version__: str
__git_commit__: str

class ModelError(ValueError): ...

def format_csv_rows(rows: np.ndarray) -> str: ...
def whitened_moments(
    factor: np.ndarray, phi: np.ndarray, m: int, y: np.ndarray, chain_group: np.ndarray, n_groups: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
def whitened_moments_mixed(
    factor: np.ndarray,
    source: np.ndarray,
    ia: np.ndarray,
    ca: np.ndarray,
    ib: np.ndarray,
    cb: np.ndarray,
    m: int,
    y: np.ndarray,
    chain_group: np.ndarray,
    n_groups: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
def band_weighted_moments(
    factor: np.ndarray,
    phi: np.ndarray,
    m: int,
    y: np.ndarray,
    chain_group: np.ndarray,
    n_groups: int,
    basis_diag: np.ndarray,
    basis_off: np.ndarray,
) -> np.ndarray: ...
def circle_axis_lml(
    gram: np.ndarray,
    proj: np.ndarray,
    yry: float,
    logdet_r: float,
    n_rows: float,
    amplitude: float,
    length_scale: float,
    n_harmonics: int,
    grad: bool = True,
) -> tuple[bool, float | None, np.ndarray | None, np.ndarray | None, np.ndarray | None, np.ndarray | None]: ...
def scaled_bessel(n_max: int, kappa: float) -> np.ndarray: ...

class Model:
    a0_hat_um: float
    gamma_rad: float
    drift_hat_um_s: np.ndarray
    f_train_hz: Tuple[float, float]
    f_is_input: bool
    f_fixed_hz: float
    n_points: int
    has_std: bool
    @staticmethod
    def load(path: str) -> "Model": ...
    @staticmethod
    def parse(text: str, where: str = "<model>") -> "Model": ...
    def set_mean_weights(self, axis: int, weights: np.ndarray) -> None: ...
    def set_drift(self, drift_um_s: np.ndarray) -> None: ...
    def prepare_std(self) -> None: ...
    def predict(self, alpha: np.ndarray, f: np.ndarray, with_std: bool = False,
                include_noise: bool = False) -> Tuple[np.ndarray, np.ndarray]: ...
    def velocity(self, alpha: np.ndarray, f: np.ndarray) -> np.ndarray: ...
    def velocity_derivs(self, alpha: float, f: float) -> dict: ...

class HeadingSolver:
    class Path(Enum):
        exact = 0
        fast = 1
    fast_mean_error: float
    fast_var_error: float
    fourier_terms: int
    grid_size: int
    f_hz: float
    def __init__(self, model: Model, f_hz: float, kappa: float = 0.0, path: "HeadingSolver.Path" = ...,
                 grid: int = 0) -> None: ...
    def solve(self, v_des: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
    def cost(self, alpha: float, vdx: float, vdy: float) -> float: ...
    def time_solves(self, v_des: np.ndarray) -> np.ndarray: ...

class FreeFrequencySolver:
    def __init__(self, model: Model, f_min_hz: float, f_max_hz: float, grid_alpha: int = 0, grid_f: int = 0) -> None: ...
    def solve(self, v_des: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
    def cost(self, alpha: float, f: float, vdx: float, vdy: float) -> float: ...
    def time_solves(self, v_des: np.ndarray) -> np.ndarray: ...

class MpcSettings:
    horizon: int
    dt_s: float
    f_min_hz: float
    f_max_hz: float
    df_max_hz: float
    dalpha_max_rad: float
    dalpha_max_near_cell_rad: float
    df_max_near_cell_hz: float
    f_model_hz: float
    w_pos: float
    w_terminal: float
    w_df: float
    w_dalpha: float
    kappa: float
    w_obs: float
    bot_radius_um: float
    n_sigma: float
    position_sigma_um: float
    diffusion_um2_s: float
    velocity_sigma_um_s: float
    delay_frames: float
    iterations: int
    detours: bool
    global_candidate: bool
    barrier_rate: float
    barrier_n_sigma: float
    table: bool
    table_alpha: int
    table_f: int
    def __init__(self) -> None: ...
    def validate(self) -> None: ...

class MpcPlanner:
    settings: MpcSettings
    plan: np.ndarray
    last_alpha_rad: float
    last_f_hz: float
    route_obstacle: int
    route_side: int
    detour_taken: bool
    global_taken: bool
    def __init__(self, model: Model, settings: MpcSettings) -> None: ...
    def set_obstacles(self, xyr_um: np.ndarray) -> None: ...
    def reset(self, alpha_rad: float, f_hz: float) -> None: ...
    def step(self, p0_um: np.ndarray, ref_um: np.ndarray, bias_um_s: np.ndarray) -> Tuple[float, float, float, int]: ...
    def cost(self, p0_um: np.ndarray, ref_um: np.ndarray, bias_um_s: np.ndarray, u: np.ndarray) -> float: ...
    def gradient(self, p0_um: np.ndarray, ref_um: np.ndarray, bias_um_s: np.ndarray,
                 u: np.ndarray) -> Tuple[float, np.ndarray, np.ndarray]: ...
    def eval(self, alpha_rad: float, f_hz: float) -> Tuple[np.ndarray, np.ndarray, float, np.ndarray]: ...
    def predict(self, p0_um: np.ndarray, bias_um_s: np.ndarray, u: np.ndarray) -> np.ndarray: ...
    def project(self, u: np.ndarray) -> np.ndarray: ...

def solve_min_sum_lp(A: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> Tuple[np.ndarray, bool, float, float, int]: ...

class MultiBotSettings:
    dt_s: float
    f_candidates_hz: list
    headings: int
    allow_off: bool
    hold_frames: float
    n_sigma: float
    separable_tol_um_s: float
    def __init__(self) -> None: ...
    def validate(self) -> None: ...

class MultiBotPlanner:
    n_bots: int
    alpha_grid: np.ndarray
    f_grid: np.ndarray
    velocities: np.ndarray
    stds: np.ndarray
    def __init__(self, models: list, settings: MultiBotSettings) -> None: ...
    def plan(self, positions_um: np.ndarray, goals_um: np.ndarray) -> Tuple[np.ndarray, bool, float, float]: ...
    def step(self, positions_um: np.ndarray, goals_um: np.ndarray) -> dict: ...
    def reset(self) -> None: ...
    def separability(self, i: int, j: int) -> dict: ...
