"""The Gaussian-process offset predictor used during vision outages."""
import numpy as np

from ar_tracking.fusion.outage import OffsetPredictor


def test_predicts_a_slowly_varying_offset_through_white_noise():
    rng = np.random.default_rng(0)
    truth = lambda t: np.array([0.3 + 0.05 * t, -0.2 + 0.1 * np.sin(t / 4), 0.05])  # noqa: E731
    predictor = OffsetPredictor(window_s=20.0)
    for t in np.arange(0.0, 20.0, 0.2):
        p_aid = rng.normal(0, 5, 3)
        predictor.record(t, p_aid, p_aid + truth(t) + rng.normal(0, 0.02, 3))
    assert predictor.ready and not predictor.fitted
    predictor.fit(lambda p: p)
    horizon = np.arange(20.0, 22.0, 0.1)
    errors = np.array([np.linalg.norm(predictor.predict(t) - truth(t)) for t in horizon])
    # Baseline: the mean recorded offset, what a constant correction would use.
    mean_offset = np.mean([truth(t) for t in np.arange(0.0, 20.0, 0.2)], axis=0)
    baseline = np.array([np.linalg.norm(mean_offset - truth(t)) for t in horizon])
    assert errors[:10].max() < 0.05          # first second: within ~1.5 noise sigmas (3D norm)
    assert errors.max() < 0.1
    assert np.all(errors < 0.2 * baseline)
    # Far from the data the prediction returns to the mean offset instead of extrapolating.
    far = predictor.predict(200.0)
    assert np.all(np.isfinite(far)) and np.linalg.norm(far - np.array([0.8, -0.2, 0.05])) < 0.3


def test_the_alignment_at_fit_time_applies_to_every_recorded_pair():
    predictor = OffsetPredictor()
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for t in range(10):
        p_enu = np.array([t, 2.0 * t, 0.0])
        predictor.record(float(t), p_enu, R @ p_enu + [1.0, 0.0, 0.0])
    predictor.fit(lambda p: p @ R.T)
    np.testing.assert_allclose(predictor.predict(10.0), [1.0, 0.0, 0.0], atol=1e-3)


def test_recording_after_a_fit_invalidates_it():
    predictor = OffsetPredictor()
    for t in range(6):
        predictor.record(float(t), np.zeros(3), np.ones(3))
    predictor.fit(lambda p: p)
    predictor.record(6.0, np.zeros(3), np.ones(3))
    assert not predictor.fitted
    predictor.clear()
    assert not predictor.ready


def test_gps_outliers_do_not_bend_the_prediction():
    rng = np.random.default_rng(1)
    predictor = OffsetPredictor()
    for k, t in enumerate(np.arange(0.0, 20.0, 0.2)):
        jump = rng.normal(0, 3.0, 3) if k % 17 == 5 else 0.0    # a multipath jump now and then
        predictor.record(t, np.zeros(3), np.array([0.1, -0.05, 0.0]) + rng.normal(0, 0.02, 3) + jump)
    predictor.fit(lambda p: -p)   # record(p_aid_raw = 0): the offset is the vision position
    assert np.linalg.norm(predictor.predict(20.5) - [0.1, -0.05, 0.0]) < 0.03
