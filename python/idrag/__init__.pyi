"""Types of the `idrag` package (the native module `idrag._native`)."""

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

Path = Union[str, "os.PathLike[str]"]
Points = npt.ArrayLike
"""An (N, dim) array of float32 or float64 (lists go through numpy.asarray)."""
Progress = Optional[Callable[[Dict[str, Any]], None]]
"""Called with a dict per step; its "stage" names the step ("mesh", "edit", "gen",
"start", "step", "epoch", "checkpoint", "fit", "eval", "note", "warning")."""

class NumericalError(ArithmeticError):
    """The numbers failed (a NaN energy, a diverged training): the input may be
    right, but the settings do not work for it."""

class Model:
    """An opened model: procedural (parameters θ), neural (a checkpoint's decoder at
    a latent code θ) or a mesh (a signed distance, no θ)."""

    @property
    def dim(self) -> int:
        """2 or 3."""
    @property
    def theta(self) -> npt.NDArray[np.float64]:
        """The parameters an edit moves; empty for a mesh."""
    def values(self, points: Points) -> npt.NDArray[np.float32]:
        """f at points: (N,) float32."""
    def gradients(self, points: Points) -> npt.NDArray[np.float32]:
        """∇ₓf at points: (N, dim) float32."""
    def curvatures(self, points: Points, path: str = "reference") -> npt.NDArray[np.float64]:
        """Principal curvatures: (N, 2) in 3D (κ₁ ≥ κ₂), (N, 1) in 2D; convex positive.
        path: "reference" (burn autodiff) or "fast" (a decoder's jets)."""
    def probe(self, points: Points, path: str = "reference") -> Dict[str, Any]:
        """value (N,), gradient (N, dim), hessian (N, dim, dim), normal (N, dim),
        curvatures (N, dim - 1), float64, and the path used."""
    def mesh(
        self, resolution: int = 128, progress: Progress = None
    ) -> Tuple[npt.NDArray[Any], npt.NDArray[np.uint32]]:
        """(vertices (V, 3) float32, faces (F, 3) uint32); in 2D (points (V, 2),
        segments (S, 2))."""
    def render(
        self,
        size: Tuple[int, int] = (512, 512),
        orbit: float = 35.0,
        elevation: float = 20.0,
        distance: float = 3.2,
    ) -> npt.NDArray[np.uint8]:
        """A picture: (height, width, 3) uint8; size is (width, height)."""
    def edit(self, spec: Union[Mapping[str, Any], Path], progress: Progress = None) -> EditResult:
        """The full method on an edit (a dict of the edit file's JSON, an edit file,
        or a shipped example's name)."""
    def baseline(self, spec: Union[Mapping[str, Any], Path], progress: Progress = None) -> EditResult:
        """The same edit with level-set terms only (libfive's drag)."""
    def live(self, spec: Union[Mapping[str, Any], Path], drag: int = 0, baseline: bool = False) -> LiveDrag:
        """Starts a live drag of constraint `drag` (its target where the drag starts): the studio's loop on a thread of its own."""

class LiveDrag:
    def move(self, target: Sequence[float]) -> None:
        """Moves the drag's target; the solver goes on from where it is."""
    def frame(self) -> Optional[Union[Tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]], npt.NDArray[np.uint8]]]:
        """The newest surface: (vertices, faces) in 3D, the field image (H, W, 3) in 2D; None before the first."""
    @property
    def theta(self) -> Optional[npt.NDArray[np.float64]]:
        """θ of the newest frame."""
    @property
    def frames(self) -> int:
        """Frames made so far."""
    @property
    def error(self) -> Optional[float]:
        """The newest frame's measured error (median |f| of the vertices it evaluated)."""
    @property
    def note(self) -> Optional[str]:
        """What the newest frame says of itself (a preview off the surface by more than 0.003, …)."""
    def release(self, target: Optional[Sequence[float]] = None) -> EditResult:
        """Ends the drag (at the last target when omitted) and solves it as one edit from its start."""
    def cancel(self) -> None:
        """Stops the drag; nothing is solved."""

class EditResult:
    @property
    def theta(self) -> npt.NDArray[np.float64]:
        """θ after the edit."""
    @property
    def report(self) -> Dict[str, Any]:
        """The edit's report (report.json of the command line's bundle)."""
    @property
    def model(self) -> Model:
        """The model at the new θ."""
    @property
    def summary(self) -> str:
        """One line: energies, iterations, stop reason, residuals."""

class Reconstruction:
    @property
    def latent(self) -> npt.NDArray[np.float32]: ...
    @property
    def loss(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def seconds(self) -> float: ...
    @property
    def model(self) -> Model:
        """The decoder at the fitted code."""

def open(
    model: Path,
    shape: Optional[int] = None,
    latent: Union[Path, Sequence[float], npt.ArrayLike, None] = None,
    params: Union[Mapping[str, float], Path, None] = None,
) -> Model:
    """A built-in model, model JSON file, mesh (.obj) or checkpoint directory, at a
    training shape, a latent code (file or numbers) or parameter overrides."""

def models() -> List[Dict[str, Any]]:
    """The built-in procedural models with their parameters."""

def examples() -> List[Dict[str, Any]]:
    """The shipped example edits: name, figure, model (with shape or params), what it
    shows; `Model.edit` takes the name."""

def gen(
    family: Path,
    count: int,
    out: Path,
    samples: int = 500000,
    seed: int = 0,
    resolution: int = ...,
    progress: Progress = None,
) -> Dict[str, Any]:
    """DeepSDF samples of `count` random instances of a procedural family into `out`;
    returns the manifest."""

def train(
    data: Path,
    out: Path,
    config: Optional[Path] = None,
    epochs: Optional[int] = None,
    seed: Optional[int] = None,
    device: str = "flex",
    resume: bool = False,
    progress: Progress = None,
) -> Dict[str, Any]:
    """Trains an auto-decoder; Ctrl-C checkpoints the epoch in progress."""

def reconstruct(
    checkpoint: Path,
    samples: Path,
    out: Optional[Path] = None,
    solver: str = "lm",
    iterations: Optional[int] = None,
    seed: int = 0,
    device: str = "flex",
    progress: Progress = None,
) -> Reconstruction:
    """Fits a latent code to a shape's samples with the weights frozen."""

def eval(
    checkpoint: Path,
    data: Optional[Path] = None,
    shapes: int = 16,
    resolution: int = 128,
    solver: str = "lm",
    iterations: Optional[int] = None,
    device: str = "flex",
    progress: Progress = None,
) -> Dict[str, Any]:
    """IoU (2D) or Chamfer (3D) of decoded shapes against ground truth."""
