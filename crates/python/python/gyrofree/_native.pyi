"""Type stubs of the native module gyrofree._native (re-exported by the package gyrofree).

Units are SI everywhere: positions m, times s, outputs and σ_L m/s², Ω̇ rad/s², Ω rad/s.
Arrays are float64 NumPy arrays; inputs may be anything numpy.asarray reads, in C or Fortran
order (read in place when already float64).
"""

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
F64 = npt.NDArray[np.float64]
PathLike = Union[str, "os.PathLike[str]"]

__version__: str

class Layout:
    """A layout of uni-axial accelerometers on a rigid body.

    Sensor j at R_j (m) with unit direction s_j, bias b_j (m/s²) and scale k_j outputs
    y_j = k_j · s_j·[σ_L + (Ω̇× + Ω×Ω×) R_j] + b_j (m/s²).
    """

    def __init__(
        self,
        positions: ArrayLike,
        directions: ArrayLike,
        names: Optional[Sequence[str]] = None,
        bias: Optional[ArrayLike] = None,
        scale: Optional[ArrayLike] = None,
        noise: Optional[ArrayLike] = None,
    ) -> None:
        """positions (N, 3) m; directions (N, 3), normalised here; names default a1 … aN;
        bias (N,) m/s² (default 0); scale (N,) (default 1); noise (N,) 1-σ m/s² (optional).
        Raises ValueError on bad input (zero direction, duplicate name, wrong shape)."""
    @staticmethod
    def from_csv(path: PathLike) -> "Layout":
        """Reads a layout CSV (name,x,y,z,dx,dy,dz[,bias,scale,noise]); errors name the file,
        line and column as the CLI does (ValueError)."""
    def to_csv(self, path: PathLike) -> None:
        """Writes the layout CSV (shortest round-trip numbers)."""
    @property
    def names(self) -> List[str]:
        """Sensor names, in order."""
    @property
    def positions(self) -> F64:
        """(N, 3) positions R_j, m."""
    @property
    def directions(self) -> F64:
        """(N, 3) unit sensitive directions s_j."""
    @property
    def bias(self) -> F64:
        """(N,) instrument biases b_j, m/s²."""
    @property
    def scale(self) -> F64:
        """(N,) scale factors k_j (1 = ideal)."""
    @property
    def noise(self) -> Optional[F64]:
        """(N,) white-noise 1-σ per sensor, m/s², or None."""
    def __len__(self) -> int: ...
    def outputs(self, accel: ArrayLike, ang_accel: ArrayLike, ang_rate: ArrayLike) -> F64:
        """(N,) outputs y (m/s²) for one motion sample: σ_L (m/s²), Ω̇ (rad/s²), Ω (rad/s)."""
    def info(
        self, rate: Optional[ArrayLike] = None, noise_sigma: Optional[float] = None
    ) -> Dict[str, Any]:
        """What one sample determines, as `gyrofree layout info`: ranks and condition numbers of
        H = [s c] and [H G], the solution class, and the Cramér–Rao bound (1-σ per axis) at Ω =
        rate (rad/s, default [1, 1, 1]) for noise_sigma (m/s², default the layout's noise
        column, else 0.01)."""

def solver_names() -> List[str]:
    """The solver names reconstruct accepts: the special arrangements, then the general
    solvers (the CLI's registry)."""

def default_solver(layout: Layout) -> str:
    """The solver reconstruct(layout, ..., solver=None) uses: the CLI's default for it."""

def reconstruct(
    layout: Layout,
    data: ArrayLike,
    t: Optional[ArrayLike] = None,
    dt: Optional[float] = None,
    solver: Optional[str] = None,
    initial_rate: Optional[ArrayLike] = None,
    noise_sigma: Optional[float] = None,
    ignore_clocks: bool = False,
) -> Dict[str, F64]:
    """σ_L, Ω̇ and Ω at every sample of data (n, N) m/s², with times t (n,) s or interval dt s.

    A layout read from a file with the units' sampling clocks (calibrate-array's output) is
    refused (ValueError) unless ignore_clocks=True: the CLI tracks the units' sampling offsets
    there and this function does not; with True it equals `gyrofree reconstruct --no-clocks`.

    Returns t (n,), accel (n, 3) m/s², ang_accel (n, 3) rad/s², ang_rate (n, 3) rad/s and the
    CLI's diagnostic columns for the solver (branches, separation rad/s, crb_rate rad/s with a
    noise level), bit for bit the numbers of `gyrofree reconstruct`. solver None is the CLI's
    default. Releases the GIL; Ctrl-C raises KeyboardInterrupt. ValueError on bad input,
    RuntimeError when a solver fails at a sample."""

def simulate(
    layout: Layout,
    profile_or_motion: Union[str, "os.PathLike[str]", Mapping[str, ArrayLike]],
    noise: float = 0.0,
    seed: int = 0,
    samples: Optional[int] = None,
    dt: Optional[float] = None,
    initial_rate: Optional[ArrayLike] = None,
    integrator: Optional[str] = None,
    noise_kind: str = "gaussian",
) -> Dict[str, F64]:
    """A motion ("paper", a profile TOML path, or a dict accel/ang_accel/ang_rate (n, 3) [+ t])
    and the layout's outputs with noise (m/s², σ or half-width) from seed. Returns t, accel,
    ang_accel, ang_rate and data (n, N) m/s²; bit for bit `gyrofree simulate`."""

def calibrate(
    layout: Layout,
    motion: Mapping[str, ArrayLike],
    data: ArrayLike,
    bias: bool = False,
    scale: bool = False,
    method: str = "gn",
    max_iterations: int = 50,
) -> Tuple[Layout, List[Dict[str, Any]]]:
    """Each sensor's position and direction (and bias, scale) from data (n, N) m/s² under the
    known motion (dict accel, ang_accel, ang_rate, each (n, 3)); method "gn" or "lm". Returns
    the calibrated Layout and one report per sensor (iterations, converged, residual_rms m/s²,
    condition, 1-σ of position m, direction, angle rad, bias, scale; covariances)."""

def read_mimu4444bt(path: PathLike) -> Dict[str, Any]:
    """Decodes a MIMU4444BT recording: t (n,) s, accel (n, 24) m/s² (board frame, columns
    imu1_x … imu8_z as names), gyro (n, 8, 3) rad/s (board frame), names, packets,
    skipped_bytes."""

def mimu_layout(positions_csv: PathLike) -> Layout:
    """The nominal 24-sensor layout of the board's accelerometer axes from IMU_positions.csv."""

def cfc_filter(
    x: ArrayLike,
    dt: float,
    cfc: Union[float, str],
    iso: bool = False,
    padding: str = "reflect",
    pad_ms: float = 10.0,
) -> F64:
    """SAE J211-1 CFC filter (zero-phase 2-pole Butterworth) of x (n,) or (n, k) sampled at dt
    s; cfc a number (1000, 600, 180, 60, …) or an ISO-MME letter A–D; iso: ISO 6487 constant;
    padding "reflect" / "hold" / "none" over pad_ms ms. Returns an array of x's shape."""

def impact(
    motion: Mapping[str, ArrayLike],
    point: Optional[ArrayLike] = None,
    axes: str = "x,y,z",
    filtered: bool = True,
    iso: bool = False,
    bric_critical: Optional[ArrayLike] = None,
) -> Dict[str, Any]:
    """Head-impact criteria of a motion dict (t, accel, ang_accel, ang_rate; layout frame):
    hic15, hic36 (value, t1, t2), bric, damage, peak_accel_g (g), peak_ang_rate (rad/s),
    peak_ang_accel (rad/s²) and the J211-axis channels used; as `gyrofree impact`."""
