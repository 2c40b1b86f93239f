"""The thesis's four lighting conditions as lights, exposure and sensor settings.

Radiometry is linear and relative: an irradiance of 1 is "a well lit lab bench". Each
frame draws its own lights from the condition's ranges (so "daylight" varies from frame
to frame, as the thesis's did), then the camera's auto-exposure picks an exposure that
brings a centre-weighted mix of body paint and socket plastic to mid-grey, up to the
sensor's highest gain. That cap is what makes "dark" dark and noisy.

Conditions (thesis §4.2.2, §5.1):

* ``led``      adequate LED light: two lamps set up around the socket, a dim room.
* ``daylight`` varying natural light: sun from a random direction, bright sky, and
               sometimes a hard shadow edge across the scene.
* ``dark``     no light: only stray light, the camera at full gain, long exposure.
* ``glare``    excessive light: a strong lamp close to the camera whose mirror
               highlight on the glossy black plastic burns out part of the socket.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .socket3d import Material

CONDITIONS = ("led", "daylight", "dark", "glare")


@dataclass(frozen=True)
class Light:
    """A point light (``position`` mm, socket frame) or a directional one (``direction``).

    irradiance: (B, G, R) on a surface facing it, at the socket origin (point lights
    fall off with the inverse square of the distance from there).
    """

    irradiance: tuple[float, float, float]
    position: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    """Unit vector from the scene *towards* a directional light."""


@dataclass(frozen=True)
class Glare:
    """A mirror highlight of ``lights[light]`` on the glossy planes, drawn as a soft blob."""

    light: int
    sigma_mm: float
    strength: float
    """Peak added brightness as a fraction of full scale (> 1 saturates)."""


@dataclass(frozen=True)
class Shadow:
    """A straight shadow edge in the image (a car pillar, a person): display gain ``factor`` on one side."""

    normal: tuple[float, float]
    offset_px: float
    softness_px: float
    factor: float


@dataclass(frozen=True)
class Lighting:
    """Everything about light and sensor for one frame."""

    condition: str
    lights: tuple[Light, ...]
    ambient: tuple[float, float, float]
    sky_spec: float
    """Environment reflection on glossy surfaces (bright sky on black plastic)."""
    exposure_max: float
    gain_noise: float
    """Read-noise standard deviation at unit gain, linear full-scale units."""
    blur_sigma_px: float
    motion_px: float = 0.0
    motion_angle_deg: float = 0.0
    glare: tuple[Glare, ...] = ()
    veil: float = 0.0
    """Veiling glare: display levels added everywhere (stray light in the lens)."""
    shadow: Shadow | None = None
    extras: dict = field(default_factory=dict)


def sample_lighting(condition: str, rng: np.random.Generator, cam_pos: np.ndarray, R: np.ndarray) -> Lighting:
    """Draw one frame's lights for ``condition``.

    cam_pos: camera centre in the socket frame (mm); R: socket → camera rotation (a
    lamp mounted next to the camera is placed in the camera's frame).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; known: {', '.join(CONDITIONS)}")
    u = rng.uniform
    if condition == "led":
        return Lighting("led", _led_lamps(rng), ambient=_grey(u(0.04, 0.10)), sky_spec=0.02,
                        exposure_max=8.0, gain_noise=0.0004, blur_sigma_px=u(0.5, 0.9),
                        glare=(Glare(0, u(6.0, 12.0), u(0.15, 0.35)), Glare(1, u(6.0, 12.0), u(0.15, 0.35))))
    if condition == "daylight":
        elev = np.radians(u(20.0, 70.0))
        az = u(0.0, 2.0 * np.pi)
        d = (np.sin(elev) * np.cos(az), np.sin(elev) * np.sin(az), -np.cos(elev))
        sun = u(0.2, 1.5)
        sky = u(0.12, 0.5)
        shadow = None
        if rng.random() < 0.35:
            a = u(0.0, 2.0 * np.pi)
            shadow = Shadow((float(np.cos(a)), float(np.sin(a))), u(-250.0, 250.0), u(3.0, 40.0),
                            float(((sky + 0.1 * sun) / (sky + sun)) ** (1 / 2.2)))
        return Lighting("daylight", (Light((0.9 * sun, 0.97 * sun, sun), direction=d),),
                        ambient=(1.08 * sky, 1.0 * sky, 0.9 * sky), sky_spec=u(0.03, 0.15),
                        exposure_max=8.0, gain_noise=0.0004, blur_sigma_px=u(0.5, 1.0), shadow=shadow)
    if condition == "dark":
        # a few hundredths of the LED light: the camera's longest exposure and highest gain
        # (8–16× the base) cannot make up for it
        stray = u(0.0, 0.008)
        lights = (Light(_grey(stray), position=(u(-600, 600), u(-600, -100), u(-900, -400))),)
        motion = u(1.5, 6.0) if rng.random() < 0.5 else 0.0
        return Lighting("dark", lights, ambient=_grey(u(0.001, 0.004)), sky_spec=0.0,
                        exposure_max=u(8.0, 16.0), gain_noise=0.0004, blur_sigma_px=u(0.7, 1.3),
                        motion_px=motion, motion_angle_deg=u(0.0, 180.0))
    # glare: the LED lamps plus a strong lamp within 80 mm of the camera, pointing at the socket
    off_cam = np.array([u(-80, 80), u(-80, 80), 0.0])
    lamp = cam_pos + R.T @ off_cam
    strong = u(3.0, 8.0)
    lights = _led_lamps(rng) + (Light(_grey(strong), position=tuple(float(v) for v in lamp)),)
    return Lighting("glare", lights, ambient=_grey(u(0.05, 0.12)), sky_spec=0.03, exposure_max=8.0,
                    gain_noise=0.0004, blur_sigma_px=u(0.6, 1.0),
                    glare=(Glare(2, u(6.0, 20.0), u(1.5, 4.0)),), veil=u(10.0, 40.0))


def _led_lamps(rng: np.random.Generator) -> tuple[Light, ...]:
    u = rng.uniform
    return tuple(Light((1.05 * e, 1.0 * e, 0.95 * e), position=(s * u(150, 300), -u(100, 300), -u(300, 500)))
                 for s, e in ((-1.0, u(0.6, 1.0)), (1.0, u(0.6, 1.0))))


def _grey(v: float) -> tuple[float, float, float]:
    return (v, v, v)


# ----------------------------------------------------------------------------- shading
def _rows3(a) -> np.ndarray:
    """``np.atleast_2d`` for (3,) or (k, 3) points and normals, without its Python overhead."""
    a = np.asarray(a)
    return a.reshape(1, 3) if a.ndim == 1 else a


def _norms(v: np.ndarray) -> np.ndarray:
    """Euclidean norms over the last axis, kept: ``np.linalg.norm(v, axis=-1, keepdims=True)``'s own
    arithmetic (``sqrt(add.reduce(v * v))``) without its argument handling; shading calls it twice."""
    return np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))


class Shader:
    """Flat shading of surface patches into display values, for one frame's lights and exposure."""

    def __init__(self, lighting: Lighting, cam_pos: np.ndarray) -> None:
        self.lighting = lighting
        self.cam_pos = np.asarray(cam_pos, np.float64)
        self.exposure = 1.0
        self._E = np.array([lt.irradiance for lt in lighting.lights], np.float64).reshape(-1, 3)
        self._amb = np.asarray(lighting.ambient, np.float64)
        # made once, as light_dirs runs some 40 times a frame: the suns as (index, direction), the
        # point lights as arrays (index, position, |position|²), handled in one broadcast
        points = [(j, np.asarray(lt.position)) for j, lt in enumerate(lighting.lights) if lt.position is not None]
        self._sun_lights = [(j, lt.direction) for j, lt in enumerate(lighting.lights) if lt.position is None]
        self._point_ix = np.array([j for j, _ in points], np.intp)
        self._point_pos = np.array([p for _, p in points], np.float64).reshape(-1, 3)
        self._point_p2 = np.array([float(p @ p) for _, p in points], np.float64)
        self._only_points = not self._sun_lights and bool(np.all(self._point_ix == np.arange(len(self._point_ix))))
        """Every light is a point light, in order: light_dirs returns the broadcast result as it is."""

    @property
    def n_lights(self) -> int:
        return len(self.lighting.lights)

    def light_dirs(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(k, L, 3) unit vectors towards each light and (k, L) inverse-square falloff."""
        points = _rows3(points)
        if len(self._point_ix):
            # (k, P, 3): the same element-wise operations as one light at a time (the same values),
            # in a handful of numpy calls instead of five per light (~40 calls a frame)
            v = self._point_pos - points[:, None, :]
            d2 = np.einsum("klj,klj->kl", v, v)
            point_dirs, point_fall = v / np.sqrt(d2)[:, :, None], self._point_p2 / d2
            if self._only_points:
                return point_dirs, point_fall
        dirs = np.empty((len(points), self.n_lights, 3))
        fall = np.ones((len(points), self.n_lights))
        for j, direction in self._sun_lights:
            dirs[:, j] = direction
        if len(self._point_ix):
            dirs[:, self._point_ix], fall[:, self._point_ix] = point_dirs, point_fall
        return dirs, fall

    def radiance(self, mat: Material, normals: np.ndarray, points: np.ndarray, ao: float | np.ndarray = 1.0,
                 light_frac: np.ndarray | None = None) -> np.ndarray:
        """(k, 3) linear radiance of patches: Lambert + Blinn-Phong + ambient·ao + sky reflection.

        light_frac: (k, L) fraction of each patch lit by each light (cast shadows), default 1.
        Some 25 calls a frame on a dozen patches each, so numpy's Python wrappers were a third of
        its time: ``np.maximum(x, 0)`` is what ``np.clip(x, 0, None)`` runs, ``_norms`` what
        ``np.linalg.norm`` runs (the same values); ~52 → ~36 µs a call.
        """
        normals = _rows3(normals)
        points = _rows3(points)
        dirs, fall = self.light_dirs(points)
        ndl = np.maximum(np.einsum("kj,klj->kl", normals, dirs), 0.0)
        w = ndl * fall
        if light_frac is not None:
            w = w * light_frac
        diffuse = w @ self._E
        ao_col = np.asarray(ao, np.float64).reshape(-1, 1)  # (1, 1) or (k, 1): broadcasts as (k,) would
        L = np.asarray(mat.albedo) * (diffuse + ao_col * self._amb)
        view = self.cam_pos - points
        view /= _norms(view)
        if mat.spec > 0:
            h = dirs + view[:, None, :]
            h /= _norms(h)
            ndh = np.maximum(np.einsum("kj,klj->kl", normals, h), 0.0)
            # normalised Blinn-Phong (the diffuse term omits 1/π, so the lobe omits it too)
            spec = mat.spec * (mat.shininess + 8.0) / 8.0 * (ndh ** mat.shininess) * ndl * fall
            if light_frac is not None:
                spec = spec * light_frac
            L = L + spec @ self._E
        if self.lighting.sky_spec > 0 and mat.gloss:
            ndv = np.clip(np.einsum("kj,kj->k", normals, view), 0.0, 1.0)
            L = L + (mat.gloss / 255.0) * self.lighting.sky_spec * (ao_col * ndv[:, None])
        return L

    def display(self, L: np.ndarray) -> np.ndarray:
        """Linear radiance → 8-bit display values (exposure, clip, sRGB curve)."""
        x = np.clip(np.asarray(L) * self.exposure, 0.0, 1.0)
        v = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
        return 255.0 * v

    def shade(self, mat: Material, normals: np.ndarray, points: np.ndarray, ao: float | np.ndarray = 1.0,
              light_frac: np.ndarray | None = None) -> np.ndarray:
        """(k, 3) display colours (floats 0..255, BGR)."""
        return self.display(self.radiance(mat, normals, points, ao, light_frac))

    def auto_expose(self, body: Material, plastic: Material) -> float:
        """Auto-exposure: the frame's mean (mostly paint, some socket plastic) → 18 % grey."""
        n = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
        p = np.array([[0.0, 60.0, -35.0], [0.0, 17.0, 0.0]])
        L = np.concatenate([self.radiance(body, n[:1], p[:1]), self.radiance(plastic, n[1:], p[1:])])
        meter = float(0.75 * np.mean(L[0]) + 0.25 * np.mean(L[1]))
        self.exposure = float(np.clip(0.18 / max(meter, 1e-6), 0.05, self.lighting.exposure_max))
        return self.exposure
