"""Pinhole depth cameras and their random placement around an object.

Frames and units: everything is in the object frame of the cartbench contract (z up, the
object's front faces -x, lengths in D, the rest-box diagonal). A :class:`Camera` pose is the 4x4
camera-to-object transform with OpenCV camera axes: x right, y down, z forward (the viewing
direction).

Pixel convention (OpenCV): the pixel in row ``i`` and column ``j`` has its centre at image
coordinates ``(u, v) = (j, i)``; the image spans ``u in [-0.5, W - 0.5]``, so a centred camera has
``cx = (W - 1) / 2`` and ``cy = (H - 1) / 2``. The ray of pixel ``(i, j)`` in camera coordinates is
``((j - cx) / fx, (i - cy) / fy, 1)``; every renderer casts or rasterises exactly that ray, so a
pixel's point is ``C + z * R @ ray`` with ``z`` the depth along the camera's z axis.

Placement (:func:`sample_camera`): the camera looks at the target (plus a small random look-at
jitter) from ``distance`` D away, at ``azimuth`` degrees about +z measured from the object's front
direction -x (counter-clockwise seen from above: azimuth 90 puts the camera on the -y side) and
``elevation`` degrees above the horizontal plane through the target. The default ranges keep it
in the front hemisphere, above the object's mid-height.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from cartbench.errors import CartbenchError, DataFormatError

#: OpenCV camera axes expressed in OpenGL camera axes (x right, y up, z backward) and back.
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def _as_range(name: str, value, *, lo_bound: float, hi_bound: float, open_lo: bool = False):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise CartbenchError(
            f"camera settings: {name}: expected a pair (low, high), got {value!r}"
        ) from None
    ok_lo = lo > lo_bound if open_lo else lo >= lo_bound
    if not (math.isfinite(lo) and math.isfinite(hi) and ok_lo and lo <= hi and hi <= hi_bound):
        bound = "<" if open_lo else "<="
        raise CartbenchError(
            f"camera settings: {name}: expected {lo_bound} {bound} low <= high <= {hi_bound}, "
            f"got ({lo}, {hi})"
        )
    return (lo, hi)


@dataclass(frozen=True)
class CameraSettings:
    """Ranges a random camera is drawn from (uniformly, each independently).

    Angles in degrees, lengths in D. ``distance`` is from the camera centre to the (un-jittered)
    target. ``target_jitter`` is the half-width of a uniform box around the target that the
    camera aims at. ``depth_noise_std`` is the standard deviation of Gaussian noise added to
    each point along its viewing ray. ``near``/``far`` clip the view.

    The defaults (320x240, distance 1.5-1.8 D, vertical field of view 40-50 deg) frame the
    whole object in almost every view and give at least ~12k foreground points (median ~19-23k)
    on a cabinet-like object of diagonal 1; flat or sparse objects (laptops, tables) give far
    fewer, see ``README.md`` and :meth:`Camera.scaled`.
    """

    azimuth_deg: tuple[float, float] = (-60.0, 60.0)
    elevation_deg: tuple[float, float] = (10.0, 45.0)
    distance: tuple[float, float] = (1.5, 1.8)
    fov_y_deg: tuple[float, float] = (40.0, 50.0)
    width: int = 320
    height: int = 240
    near: float = 0.05
    far: float = 10.0
    depth_noise_std: float = 0.0
    target_jitter: float = 0.02

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(
            self,
            "azimuth_deg",
            _as_range("azimuth_deg", self.azimuth_deg, lo_bound=-180.0, hi_bound=180.0),
        )
        set_(
            self,
            "elevation_deg",
            _as_range("elevation_deg", self.elevation_deg, lo_bound=-89.0, hi_bound=89.0),
        )
        set_(
            self,
            "distance",
            _as_range("distance", self.distance, lo_bound=0.0, hi_bound=math.inf, open_lo=True),
        )
        set_(
            self, "fov_y_deg", _as_range("fov_y_deg", self.fov_y_deg, lo_bound=1.0, hi_bound=170.0)
        )
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 8192:
                raise CartbenchError(
                    f"camera settings: {name}: expected an integer in 1..8192 pixels, got {v!r}"
                )
            set_(self, name, int(v))
        for name in ("near", "far", "depth_noise_std", "target_jitter"):
            try:
                set_(self, name, float(getattr(self, name)))
            except (TypeError, ValueError):
                raise CartbenchError(
                    f"camera settings: {name}: expected a number, got {getattr(self, name)!r}"
                ) from None
        if not (0.0 < self.near < self.far and math.isfinite(self.far)):
            raise CartbenchError(
                f"camera settings: expected 0 < near < far (finite), got near={self.near}, "
                f"far={self.far}"
            )
        for name in ("depth_noise_std", "target_jitter"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise CartbenchError(f"camera settings: {name}: expected >= 0, got {v}")
        if self.distance[1] >= self.far:
            raise CartbenchError(
                f"camera settings: distance: expected below far={self.far}, "
                f"got up to {self.distance[1]}"
            )

    def to_dict(self) -> dict:
        """JSON-serialisable form (ranges as two-element lists); :meth:`from_dict` inverts it."""
        out: dict = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> CameraSettings:
        """Settings from :meth:`to_dict` output; missing keys take the defaults."""
        if not isinstance(data, Mapping):
            raise DataFormatError(f"camera settings: expected a mapping, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DataFormatError(
                f"camera settings: unknown keys {unknown}; expected some of {sorted(known)}"
            )
        kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
        return cls(**kwargs)


_EYE3 = np.eye(3)
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _check_pose(pose, where: str) -> np.ndarray:
    try:
        t = np.array(pose, dtype=np.float64)
    except (TypeError, ValueError):
        raise CartbenchError(f"{where}: expected a 4x4 matrix, got {pose!r}") from None
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise CartbenchError(f"{where}: expected a finite 4x4 matrix, got shape {t.shape}")
    r = t[:3, :3]
    err = float(np.abs(r.T @ r - _EYE3).max())
    # The last-row test is np.allclose's (rtol 1e-5, atol 1e-8) written out: it runs per link
    # per render, where allclose's own overhead showed in profiles.
    last_row_ok = bool(np.all(np.abs(t[3] - _LAST_ROW) <= 1e-8 + 1e-5 * _LAST_ROW))
    if err > 1e-6 or np.linalg.det(r) < 0 or not last_row_ok:
        raise CartbenchError(
            f"{where}: expected a rigid transform (orthonormal rotation, det +1, last row "
            f"0 0 0 1), got orthonormality error {err:.2e}, det {np.linalg.det(r):.4f}, "
            f"last row {t[3].tolist()}"
        )
    t.setflags(write=False)
    return t


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole depth camera: intrinsics in pixels, pose camera-to-object (OpenCV axes).

    ``near``/``far`` (D) clip along the camera's z axis; ``depth_noise_std`` (D) is the
    standard deviation of Gaussian noise added along each viewing ray when rendering.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    pose: np.ndarray = field(repr=False)
    near: float = 0.05
    far: float = 10.0
    depth_noise_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 8192:
                raise CartbenchError(
                    f"camera: {name}: expected an integer in 1..8192 pixels, got {v!r}"
                )
            object.__setattr__(self, name, int(v))
        for name in ("fx", "fy", "cx", "cy", "near", "far", "depth_noise_std"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise CartbenchError(f"camera: {name}: expected a finite number, got {v}")
            object.__setattr__(self, name, v)
        if not (self.fx > 0 and self.fy > 0):
            raise CartbenchError(
                f"camera: expected positive focal lengths, got fx={self.fx}, fy={self.fy}"
            )
        if not 0.0 < self.near < self.far:
            raise CartbenchError(
                f"camera: expected 0 < near < far, got near={self.near}, far={self.far}"
            )
        if self.depth_noise_std < 0:
            raise CartbenchError(
                f"camera: depth_noise_std: expected >= 0, got {self.depth_noise_std}"
            )
        object.__setattr__(self, "pose", _check_pose(self.pose, "camera: pose"))

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def look_at(
        cls,
        eye,
        target,
        *,
        width: int,
        height: int,
        fov_y_deg: float,
        near: float = 0.05,
        far: float = 10.0,
        depth_noise_std: float = 0.0,
        up=(0.0, 0.0, 1.0),
    ) -> Camera:
        """A centred camera with square pixels at ``eye`` looking at ``target`` (object frame)."""
        eye = np.asarray(eye, dtype=np.float64)
        forward = np.asarray(target, dtype=np.float64) - eye
        n = float(np.linalg.norm(forward))
        if not n > 1e-12:
            raise CartbenchError(f"camera: eye and target coincide at {eye.tolist()}")
        z = forward / n
        x = np.cross(z, np.asarray(up, dtype=np.float64))
        nx = float(np.linalg.norm(x))
        if not nx > 1e-9:
            raise CartbenchError(
                f"camera: viewing direction {z.tolist()} is parallel to up {list(up)}"
            )
        x /= nx
        y = np.cross(z, x)
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
        if not 0.0 < fov_y_deg < 180.0:
            raise CartbenchError(f"camera: fov_y_deg: expected in (0, 180), got {fov_y_deg}")
        f = (height / 2.0) / math.tan(math.radians(fov_y_deg) / 2.0)
        return cls(
            width=width,
            height=height,
            fx=f,
            fy=f,
            cx=(width - 1) / 2.0,
            cy=(height - 1) / 2.0,
            pose=pose,
            near=near,
            far=far,
            depth_noise_std=depth_noise_std,
        )

    def scaled(self, factor: float) -> Camera:
        """The same view (pose, field of view, clipping, noise) at ``factor`` times the size.

        Width and height are rounded to whole pixels and the intrinsics follow exactly, with
        the image edges fixed: ``fx' = sx fx`` and ``cx' = sx (cx + 0.5) - 0.5``, ``sx = W'/W``.
        Use it to re-render a view that gave too few points (points grow as ``factor**2``).
        """
        f = float(factor)
        if not (math.isfinite(f) and f > 0):
            raise CartbenchError(f"camera: scale factor: expected > 0, got {factor!r}")
        w, h = max(1, round(self.width * f)), max(1, round(self.height * f))
        sx, sy = w / self.width, h / self.height
        return Camera(
            width=w,
            height=h,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=sx * (self.cx + 0.5) - 0.5,
            cy=sy * (self.cy + 0.5) - 0.5,
            pose=self.pose,
            near=self.near,
            far=self.far,
            depth_noise_std=self.depth_noise_std,
        )

    # ---- queries -----------------------------------------------------------------------
    def intrinsics_matrix(self) -> np.ndarray:
        """The 3x3 OpenCV matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        """Camera centre in the object frame."""
        return np.array(self.pose[:3, 3])

    def pixel_rays(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """(M, 3) ray directions of pixels (object frame), scaled so camera-z = 1."""
        rows = np.asarray(rows, dtype=np.float64)
        cols = np.asarray(cols, dtype=np.float64)
        d = np.empty(np.broadcast_shapes(rows.shape, cols.shape) + (3,))
        np.subtract(cols, self.cx, out=d[..., 0])
        d[..., 0] /= self.fx
        np.subtract(rows, self.cy, out=d[..., 1])
        d[..., 1] /= self.fy
        d[..., 2] = 1.0
        return d @ self.pose[:3, :3].T

    def backproject(self, rows: np.ndarray, cols: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(M, 3) object-frame points at camera-z depth ``z`` on the rays of pixels (rows, cols)."""
        return self.pose[:3, 3] + np.asarray(z, dtype=np.float64)[:, None] * self.pixel_rays(
            rows, cols
        )

    def view_matrix_gl(self) -> np.ndarray:
        """4x4 object-to-camera transform with OpenGL camera axes (x right, y up, z back)."""
        return np.linalg.inv(self.pose @ _CV_TO_GL)

    # ---- serialisation -----------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-serialisable form; floats are kept at full precision for exact round trips."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "pose": [[float(v) for v in row] for row in self.pose],
            "near": self.near,
            "far": self.far,
            "depth_noise_std": self.depth_noise_std,
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> Camera:
        if not isinstance(data, Mapping):
            raise DataFormatError(f"camera: expected a mapping, got {type(data).__name__}")
        required = ("width", "height", "fx", "fy", "cx", "cy", "pose")
        optional = ("near", "far", "depth_noise_std")
        missing = [k for k in required if k not in data]
        unknown = sorted(set(data) - set(required) - set(optional))
        if missing or unknown:
            raise DataFormatError(
                f"camera: expected keys {list(required)} (and optionally {list(optional)}), "
                f"missing {missing}, unknown {unknown}"
            )
        try:
            return cls(**{k: data[k] for k in (*required, *optional) if k in data})
        except (TypeError, ValueError) as e:
            raise DataFormatError(f"camera: invalid values: {e}") from None

    def __eq__(self, other) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def sample_camera(
    rng: np.random.Generator, settings: CameraSettings | None = None, target=(0.0, 0.0, 0.0)
) -> Camera:
    """A random camera aimed at ``target`` (object frame, D) from the front hemisphere.

    Draw order (fixed, so a seed reproduces the camera): azimuth, elevation, distance, field of
    view, then the three look-at jitter components. The eye is placed relative to ``target``;
    the camera looks at ``target + jitter``.
    """
    if not isinstance(rng, np.random.Generator):
        raise CartbenchError(
            f"sample_camera: expected a numpy.random.Generator, got {type(rng).__name__}"
        )
    s = settings if settings is not None else CameraSettings()
    az = math.radians(rng.uniform(*s.azimuth_deg))
    el = math.radians(rng.uniform(*s.elevation_deg))
    dist = rng.uniform(*s.distance)
    fov = rng.uniform(*s.fov_y_deg)
    jitter = rng.uniform(-s.target_jitter, s.target_jitter, size=3)
    target = np.asarray(target, dtype=np.float64)
    direction = np.array([-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), math.sin(el)])
    return Camera.look_at(
        target + dist * direction,
        target + jitter,
        width=s.width,
        height=s.height,
        fov_y_deg=fov,
        near=s.near,
        far=s.far,
        depth_noise_std=s.depth_noise_std,
    )
