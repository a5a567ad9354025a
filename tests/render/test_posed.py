"""The posed fast path against the general ``cpu`` rasterizer: images, pose gradients, gradcheck."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgpose.errors import ShapeError
from pgpose.geometry import perturb_pose
from pgpose.render import _posed_kernels, projection, rasterize
from pgpose.render.fixed import FixedGaussians
from pgpose.render.posed import PosedGaussians, _PosedProjection
from pgpose.representations.gaussians import GaussianModel

KEYS = ("rgb", "alpha", "depth", "plane_depth", "normal", "distance")


def _posed(s):
    return PosedGaussians(s["means"], s["quats"], s["scales"], s["opacities"], s["colors"])


def _render_both(s, weights, bg):
    out, grads = {}, {}
    for name in ("reference", "posed"):
        xi = torch.zeros(6, requires_grad=True)
        T = perturb_pose(s["T_cam_world"], xi)
        if name == "reference":
            o = rasterize(s["means"], s["quats"], s["scales"], s["opacities"], s["colors"], s["K"], T,
                          s["width"], s["height"], background=bg, backend="cpu")
        else:
            o = _posed(s).render(s["K"], T, s["width"], s["height"], background=bg)
        sum((o[k] * weights[k]).sum() for k in KEYS).backward()
        out[name], grads[name] = o, xi.grad
    return out, grads


def test_constants_match_the_projection():
    assert _posed_kernels.EPS_2D == projection.EPS_2D
    assert _posed_kernels.MAX_RADIUS == projection.MAX_RADIUS


@pytest.mark.parametrize("seed,sh", [(0, None), (1, 0), (2, 1), (3, 3)])
def test_images_and_pose_gradient_match_the_rasterizer(scene, seed, sh):
    s = scene(180, seed=seed, width=53, height=37, sh_degree=sh, principal=(31.0, 11.5), focal=(45.0, 58.0))
    g = torch.Generator().manual_seed(seed)
    weights = {k: torch.rand(37, 53, 3 if k in ("rgb", "normal") else 1, generator=g).squeeze(-1) for k in KEYS}
    out, grads = _render_both(s, weights, torch.tensor([0.3, 0.6, 0.1]))
    ref, fast = out["reference"], out["posed"]
    assert torch.equal(ref["radii"], fast["radii"])
    for k in KEYS:
        torch.testing.assert_close(fast[k], ref[k], atol=2e-4, rtol=1e-4, msg=k)
    torch.testing.assert_close(fast["means2d"], ref["means2d"], atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(grads["posed"], grads["reference"], atol=1e-2, rtol=2e-3)


def test_culled_and_off_screen_gaussians_match(scene):
    """Gaussians behind the camera, beyond the near plane and far off-screen (clamped Jacobian)."""
    s = scene(120, seed=5, width=30, height=24)
    T = s["T_cam_world"]
    p = s["means"] @ T[:3, :3].T + T[:3, 3]
    p[:10, 2] = -p[:10, 2]  # behind
    p[10:15, 2] = 0.005  # inside the near plane
    p[15:25, 0] = p[15:25, 2] * 2.5  # far right of the image: x/z clamped
    Ti = torch.linalg.inv(T)
    s["means"] = p @ Ti[:3, :3].T + Ti[:3, 3]
    weights = {k: torch.ones(24, 30, 3 if k in ("rgb", "normal") else 1).squeeze(-1) for k in KEYS}
    out, grads = _render_both(s, weights, None)
    assert torch.equal(out["reference"]["radii"], out["posed"]["radii"])
    assert (out["posed"]["radii"][:15] == 0).all()
    for k in KEYS:
        torch.testing.assert_close(out["posed"][k], out["reference"][k], atol=2e-4, rtol=1e-4, msg=k)
    torch.testing.assert_close(grads["posed"], grads["reference"], atol=1e-2, rtol=2e-3)


def test_projection_gradcheck(scene):
    """The analytic backward against finite differences, float64, every output."""
    s = scene(25, seed=7, width=30, height=24, dtype=torch.float64)
    g = _posed(s)
    K = s["K"]
    cam = np.array([K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2]], dtype=np.float64)
    lims = np.array([-10.0, 10.0, -10.0, 10.0])  # no clamping inside the finite-difference steps
    R = s["T_cam_world"][:3, :3].clone().requires_grad_()
    t = s["T_cam_world"][:3, 3].clone().requires_grad_()
    assert torch.autograd.gradcheck(lambda R_, t_: _PosedProjection.apply(R_, t_, g, cam, lims, 30, 24, 0.01, {}),
                                    (R, t), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_fixed_gaussians_posed_and_general_paths_agree(scene):
    s = scene(150, seed=9, width=40, height=32, sh_degree=1)
    model = GaussianModel(means=s["means"], quats=s["quats"], log_scales=s["scales"].log(),
                          opacity_logits=torch.logit(s["opacities"]), sh=s["colors"])
    fast, general = FixedGaussians(model, 0.0, posed=True), FixedGaussians(model, 0.0, posed=False)
    T, K = s["T_cam_world"], s["K"]
    a, b = fast.render(K, T, (40, 32)), general.render(K, T, (40, 32))
    for k in KEYS:
        torch.testing.assert_close(a[k], b[k], atol=2e-4, rtol=1e-4, msg=k)


def test_bad_shapes_are_reported(scene):
    s = scene(10, seed=0)
    with pytest.raises(ShapeError, match="quats"):
        PosedGaussians(s["means"], s["quats"][:, :3], s["scales"], s["opacities"], s["colors"])
    with pytest.raises(ShapeError, match="colors"):
        PosedGaussians(s["means"], s["quats"], s["scales"], s["opacities"], s["colors"][:5])
    with pytest.raises(ShapeError, match="T_cam_obj"):
        _posed(s).render(s["K"], torch.eye(3), 10, 10)


def test_rgb_channels_give_the_same_colour_alpha_and_pose_gradient(scene):
    s = scene(150, seed=11, width=41, height=29, sh_degree=1)
    g = _posed(s)
    bg = torch.tensor([0.2, 0.5, 0.7])
    res = {}
    for channels in ("all", "rgb"):
        xi = torch.zeros(6, requires_grad=True)
        out = g.render(s["K"], perturb_pose(s["T_cam_world"], xi), 41, 29, background=bg, channels=channels)
        (out["rgb"].square().sum() + 3.0 * out["alpha"].sum()).backward()
        res[channels] = (out, xi.grad)
    assert set(res["rgb"][0]) == {"rgb", "alpha", "radii", "means2d", "depths"}
    for k in ("rgb", "alpha"):
        torch.testing.assert_close(res["rgb"][0][k], res["all"][0][k], atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(res["rgb"][1], res["all"][1], atol=1e-4, rtol=1e-5)
    with pytest.raises(ValueError, match="channels"):
        g.render(s["K"], s["T_cam_world"], 41, 29, channels="depth")


def test_rgbn_channels_give_the_same_normal_and_its_pose_gradient(scene):
    s = scene(150, seed=12, width=37, height=31)
    g = _posed(s)
    res = {}
    for channels in ("all", "rgbn"):
        xi = torch.zeros(6, requires_grad=True)
        out = g.render(s["K"], perturb_pose(s["T_cam_world"], xi), 37, 31, channels=channels)
        (out["rgb"].square().sum() + (out["normal"] * torch.tensor([0.3, -1.0, 2.0])).sum()).backward()
        res[channels] = (out, xi.grad)
    assert set(res["rgbn"][0]) == {"rgb", "alpha", "normal", "radii", "means2d", "depths"}
    for k in ("rgb", "alpha", "normal"):
        torch.testing.assert_close(res["rgbn"][0][k], res["all"][0][k], atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(res["rgbn"][1], res["all"][1], atol=1e-4, rtol=1e-5)


@pytest.mark.parametrize("posed", [True, False])
def test_colour_without_pose_gradient_is_the_geometry_gradient(scene, posed):
    """``colour_grad=False``: the same image; the pose gradient of a render whose colours are the
    SH evaluated at the pose and held fixed (the view dependence passes no gradient on)."""
    from pgpose.render.sh import eval_sh

    s = scene(150, seed=13, width=41, height=29, sh_degree=1)
    model = GaussianModel(means=s["means"], quats=s["quats"], log_scales=s["scales"].log(),
                          opacity_logits=torch.logit(s["opacities"]), sh=s["colors"])
    fixed = FixedGaussians(model, 0.0, posed=posed)
    T0 = s["T_cam_world"]
    cam = -(T0[:3, :3].T @ T0[:3, 3])
    dirs = s["means"] - cam
    rgb = eval_sh(s["colors"], dirs / dirs.norm(dim=-1, keepdim=True), 1).detach()
    constant = FixedGaussians(GaussianModel(means=s["means"], quats=s["quats"], log_scales=s["scales"].log(),
                                            opacity_logits=torch.logit(s["opacities"]), sh=rgb[:, None, :] * 0), 0.0,
                              posed=posed)
    constant.colors = rgb  # RGB colours, view-independent (the posed path takes them as they are)
    if constant._posed is not None:
        constant._posed = PosedGaussians(constant.means, constant.quats, constant.scales, constant.opacities, rgb)
    res = {}
    for name, g, kw in (("free", fixed, {}), ("detached", fixed, {"colour_grad": False}), ("constant", constant, {})):
        xi = torch.zeros(6, requires_grad=True)
        out = g.render(s["K"], perturb_pose(T0, xi), (41, 29), backend="cpu", channels="rgb", **kw)
        (out["rgb"].square().sum() + 3.0 * out["alpha"].sum()).backward()
        res[name] = (out["rgb"].detach(), xi.grad)
    torch.testing.assert_close(res["detached"][0], res["free"][0], atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(res["detached"][0], res["constant"][0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(res["detached"][1], res["constant"][1], atol=1e-4, rtol=1e-4)
    assert not torch.allclose(res["detached"][1], res["free"][1], atol=1e-6, rtol=1e-5)  # the SH term is gone
