"""The imaging chain after the optics: exposure, illumination defects, sensor noise, gamma, JPEG.

Radiance is linear in [0, 1] (1 = white paper under the nominal light at exposure 1);
the output is 8-bit. Order: illumination field (low light, gradient, glare, brightness
steps) x exposure -> shot noise (Poisson in electrons of a full well, by its normal
approximation) + read noise (Gaussian, full-scale units) -> x gain -> clip -> gamma -> 8 bit
-> optional JPEG.
"""
import cv2
import numpy as np


def illumination_factor(im, t_s: float) -> float:
    """The global brightness factor at t_s: exposure, gain, low light and every step passed."""
    factor = im.exposure * im.gain * im.low_light
    for step_t, step_factor in im.brightness_steps:
        if t_s >= step_t:
            factor *= step_factor
    return factor


def apply_imaging(radiance: np.ndarray, im, t_s: float, rng: np.random.Generator | None) -> np.ndarray:
    h, w = radiance.shape[:2]
    signal = radiance * np.float32(illumination_factor(im, t_s) / im.gain)
    if im.gradient is not None:
        start, end, angle = im.gradient
        u, v = np.meshgrid(np.linspace(-0.5, 0.5, w, dtype=np.float32), np.linspace(-0.5, 0.5, h, dtype=np.float32))
        s = np.clip(u * np.cos(angle) + v * np.sin(angle) + 0.5, 0.0, 1.0)
        signal = signal * (start + (end - start) * s)[..., None]
    if im.glare is not None:
        gu, gv, radius, strength = im.glare
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        signal = signal + (strength * np.exp(-((u - gu) ** 2 + (v - gv) ** 2) / (2 * radius ** 2)))[..., None]
    if rng is not None and (im.shot_full_well > 0 or im.gaussian_sigma > 0):
        # Shot noise (Poisson in electrons, by its normal approximation, exact enough above ~20 e-)
        # and read noise are independent Gaussians: one draw with the summed variance.
        variance = np.float32(im.gaussian_sigma ** 2)
        if im.shot_full_well > 0:
            variance = np.clip(signal, 0, None) * np.float32(1.0 / im.shot_full_well) + variance
        signal = signal + np.sqrt(variance) * rng.standard_normal(signal.shape, dtype=np.float32)
    if im.gamma != 1.0:
        signal = np.clip(signal * np.float32(im.gain), 0.0, 1.0) ** np.float32(1.0 / im.gamma)
        image = cv2.convertScaleAbs(signal, alpha=255.0)
    else:
        # Non-negative in, so |x| is x; convertScaleAbs rounds and saturates at 255 in one pass.
        np.maximum(signal, 0.0, out=signal)
        image = cv2.convertScaleAbs(signal, alpha=255.0 * im.gain)
    if im.encoding == 'mono8':
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif im.encoding == 'rgb8':
        image = np.ascontiguousarray(image[..., ::-1])
    if im.jpeg_in_raw:
        ok, buf = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, im.jpeg_quality])
        image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return image
