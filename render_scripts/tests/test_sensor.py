"""The twin's sensor model: noise level vs the quoted model, quantisation, edge dropouts, determinism."""
from __future__ import annotations

import numpy as np
import pytest

from render_scripts import sensor, ycb

K = ycb.K_matrix(500.0, 500.0, 99.5, 79.5)


def plane(z, w=200, h=160):
    return np.full((h, w), z, np.float32)


def test_noise_grows_with_z_squared_as_modelled():
    m = sensor.SensorModel(random_drop=0.0)
    stds = {}
    for z in (1.0, 2.0):
        d = plane(z)
        noisy = sensor.noisy_depth(d, K, np.random.default_rng(0), m)
        e = (noisy - d)[noisy > 0]
        want = m.sigma_scale * (m.sigma0_m + m.sigma_quad_m * (z - m.sigma_z0_m) ** 2)
        assert abs(e.std() / want - 1) < 0.1, f"z={z}: std {e.std() * 1e3:.2f} mm, model {want * 1e3:.2f} mm"
        assert abs(e.mean()) < 0.1 * want
        stds[z] = e.std()
    assert stds[2.0] > 3 * stds[1.0]


def test_quantised_to_whole_mm_like_the_real_depth_and_png_roundtrip():
    d = plane(0.8123456)
    noisy = sensor.noisy_depth(d, K, np.random.default_rng(1))
    v = noisy[noisy > 0].astype(np.float64) * 1000
    assert np.abs(v - np.round(v)).max() < 1e-3
    png = sensor.depth_to_png16(noisy)
    assert png.dtype == np.uint16
    assert (png[noisy > 0] % 10 == 0).all()  # as every value of the real 0050/000629 depth PNG
    np.testing.assert_array_equal(png[noisy > 0], np.round(v * 10).astype(np.uint16))
    assert (png[noisy == 0] == 0).all()
    fine = sensor.noisy_depth(d, K, np.random.default_rng(1), sensor.SensorModel(quant_m=1e-4))
    v = fine[fine > 0].astype(np.float64) * 10000
    assert np.abs(v - np.round(v)).max() < 1e-2 and (np.round(v) % 10 != 0).mean() > 0.5


def test_block_noise_has_unit_variance_and_longer_correlation_with_larger_blocks():
    lag2 = []
    for b in (1, 2, 3, 4):
        n = sensor.correlated_noise(np.random.default_rng(b), 600, 800, b).astype(np.float64)
        assert abs(n.std() - 1) < 0.03, (b, n.std())
        assert abs(n.mean()) < 0.03
        lag2.append(np.corrcoef(n[:, :-2].ravel(), n[:, 2:].ravel())[0, 1])
    assert abs(lag2[0]) < 0.02 and lag2[1] < lag2[2] < lag2[3]
    with pytest.raises(ValueError, match="noise_block"):
        sensor.correlated_noise(np.random.default_rng(0), 10, 10, 0)


def test_dropouts_at_depth_edges_mostly_on_far_side():
    d = plane(1.5)
    d[:, :100] = 0.9  # near surface on the left
    m = sensor.SensorModel(random_drop=0.0)
    noisy = sensor.noisy_depth(d, K, np.random.default_rng(2), m)
    far_edge = noisy[:, 100] == 0
    near_edge = noisy[:, 99] == 0
    interior = noisy[:, 150] == 0
    assert far_edge.mean() > 0.5 and near_edge.mean() < 0.35 and interior.mean() == 0


def test_no_surface_stays_zero_and_seeded():
    d = plane(1.0)
    d[:20] = 0
    a = sensor.noisy_depth(d, K, np.random.default_rng(5))
    b = sensor.noisy_depth(d, K, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert (a[:20] == 0).all()


def test_incidence_angle_from_depth_of_a_tilted_plane():
    h, w = 160, 200
    u = (np.arange(w) - K[0, 2]) / K[0, 0]
    v = (np.arange(h) - K[1, 2]) / K[1, 1]
    # plane z = 1 + 0.5 x  ->  normal ~ (-0.5, 0, 1); at the principal point the angle is atan(0.5)
    uu, vv = np.meshgrid(u, v)
    z = 1.0 / (1.0 - 0.5 * uu)
    theta = sensor.incidence_angle(z, K)
    n = np.array([-0.5, 0.0, 1.0]) / np.sqrt(1.25)
    for r, c in ((80, 100), (20, 30), (150, 180)):
        ray = np.array([u[c], v[r], 1.0])
        want = np.arccos(abs(n @ ray) / np.linalg.norm(ray))
        assert abs(theta[r, c] - want) < 1e-4, (r, c, theta[r, c], want)


def test_projector_shadow_band_left_of_occluders():
    d = plane(1.5)
    d[:, 100:140] = 0.9  # a near bar: its left edge casts the shadow band on the far plane
    m = sensor.SensorModel(random_drop=0.0, edge_drop_far=0.0, edge_drop_near=0.0)
    noisy = sensor.noisy_depth(d, K, np.random.default_rng(3), m)
    left_band = (noisy[:, 96:100] == 0).mean()     # up to 5 px left of the bar, far surface
    right_side = (noisy[:, 140:144] == 0).mean()   # right of the bar: no shadow
    assert left_band > 0.4 and right_side == 0.0
    assert (noisy[:, 100:140] > 0).all()           # the occluder itself keeps its depth


def test_overrides_from_json_replace_fields_and_name_bad_ones():
    import pytest
    m = sensor.SensorModel.with_overrides('{"sigma_angle_m": 0, "noise_block": 1}')
    assert m.sigma_angle_m == 0.0 and isinstance(m.sigma_angle_m, float)
    assert m.noise_block == 1 and isinstance(m.noise_block, int)
    assert m.sigma0_m == sensor.SensorModel().sigma0_m
    assert sensor.SensorModel.with_overrides(None) == sensor.SensorModel()
    for text, field in [('{"sigma_angle": 0}', "sigma_angle"), ('{"sigma0_m": "x"}', "sigma0_m"),
                        ('{"noise_block": 1.5}', "noise_block"), ("[1]", "JSON object"), ("{", "not JSON")]:
        with pytest.raises(ValueError, match=field):
            sensor.SensorModel.with_overrides(text)
    # without the incidence term, a grazing surface is as noisy as a frontal one at the same depth
    d = plane(1.0)
    grazing = np.full(d.shape, np.deg2rad(75.0), np.float32)
    normals = np.stack([np.sin(grazing), np.zeros_like(grazing), -np.cos(grazing)], -1)
    flat = sensor.SensorModel.with_overrides('{"sigma_angle_m": 0, "random_drop": 0}')
    a = sensor.noisy_depth(d, K, np.random.default_rng(3), flat, normals)
    b = sensor.noisy_depth(d, K, np.random.default_rng(3), sensor.SensorModel(random_drop=0.0), normals)
    assert np.std(a[a > 0] - 1.0) < 0.6 * np.std(b[b > 0] - 1.0)
