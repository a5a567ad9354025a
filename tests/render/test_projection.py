"""EWA projection: 2D means/covariances against autograd Jacobians of the pinhole map."""

from __future__ import annotations

import torch

from pgpose.geometry import project_points, quat_to_rotmat, transform_points
from pgpose.render.checks import check_inputs
from pgpose.render.projection import EPS_2D, project_gaussians


def test_mean_and_covariance_match_linearised_projection(scene):
    s = scene(20, seed=0, dtype=torch.float64, width=60, height=50)
    s["K"][0, 1] = 3.0  # skew is supported
    inp = check_inputs(**s, background=None, sh_degree=None, near=0.01)
    proj = project_gaussians(inp)
    p_cam = transform_points(s["T_cam_world"], s["means"])
    assert torch.allclose(proj.means2d, project_points(p_cam, s["K"]), atol=1e-10)
    conics = proj.conics
    for i in range(20):
        uv = proj.means2d[i]
        if not (-0.3 * 60 < uv[0] < 1.3 * 60 and -0.3 * 50 < uv[1] < 1.3 * 50):
            continue  # outside the Jacobian clamp region
        J = torch.autograd.functional.jacobian(lambda x: project_points(x[None], s["K"])[0], p_cam[i])
        R = s["T_cam_world"][:3, :3] @ quat_to_rotmat(s["quats"][i])
        cov3 = R @ torch.diag(s["scales"][i] ** 2) @ R.T
        cov2 = J @ cov3 @ J.T + EPS_2D * torch.eye(2, dtype=torch.float64)
        inv = torch.linalg.inv(cov2)
        assert torch.allclose(torch.stack((inv[0, 0], inv[0, 1], inv[1, 1])), conics[i], rtol=1e-9)
        radius = torch.ceil(3 * torch.sqrt(torch.linalg.eigvalsh(cov2).max()))
        if proj.radii[i] > 0:
            assert proj.radii[i] == radius


def test_normals_face_camera_and_order_is_front_to_back(scene):
    s = scene(50, seed=1)
    proj = project_gaussians(check_inputs(**s, background=None, sh_degree=None, near=0.01))
    p_cam = transform_points(s["T_cam_world"], s["means"])
    normal = proj.features[:, 4:7]
    assert ((normal * p_cam).sum(-1) <= 0).all()
    assert torch.allclose(normal.norm(dim=-1), torch.ones(50), atol=1e-5)
    assert (proj.depths[proj.order].diff() >= 0).all()


def test_near_plane_culls(scene):
    s = scene(30, seed=2)
    proj = project_gaussians(check_inputs(**s, background=None, sh_degree=None, near=2.0))
    assert (proj.radii[proj.depths <= 2.0] == 0).all()
    assert set(proj.order.tolist()) == set(torch.nonzero(proj.radii > 0)[:, 0].tolist())
