"""visualization_msgs/MarkerArray frames of replays (for Foxglove's 3D panel / RViz).

The planar models move in their x-z plane; in 3-D that is the world's x-z plane
(y = 0). Every replay is drawn in a frame of its own, ``replay_NN``, placed by a
static transform ``world -> replay_NN`` at y = (NN + 1) * spacing, so the replays of
one plan stand side by side and their spread is visible; the plan itself (what the
optimizer predicted) is drawn the same way, translucent, in frame ``plan`` at y = 0.
Each frame holds the terrain (coloured by friction: blue slippery ... red grippy; a
terrain profile as its surface with the friction patches in colour and the band
mean +- 2 sigma of its height, see :meth:`FrameBuilder.profile_markers`),
the robot, its contact points (red while a contact carries force), the goal line
and a label, each in a namespace ``<lane>/<part>`` (``replay_03/robot``): RViz and
Foxglove key markers by (namespace, id), so the lanes draw side by side. What the
robot looks like is its display in the robot registry
(:mod:`erm_planner.robots`): the keypoints of its symbolic model (the base body at the
first, the links as a line through all of them) and the base body's shape and size.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..robots import get_robot

_SHAPES = {"cube": Marker.CUBE, "sphere": Marker.SPHERE}


def _point(xz) -> Point:
    return Point(x=float(xz[0]), y=0.0, z=float(xz[1]))


def _color(r, g, b, a=1.0) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def friction_color(mu: float, low: float = 0.3, high: float = 0.7) -> ColorRGBA:
    s = 0.5 if high <= low else min(1.0, max(0.0, (mu - low) / (high - low)))
    return _color(s, 0.35, 1.0 - s, 1.0)


class FrameBuilder:
    """Builds the MarkerArray of one time instant for a set of lanes (replays / plan)."""

    def __init__(self, model: str, parameters: dict, x_range: tuple[float, float],
                 goal_x: float, friction_range: tuple[float, float] = (0.3, 0.7)):
        self.model = model
        self.parameters = parameters
        self.robot = get_robot(model)
        self.x_range = x_range
        self.goal_x = goal_x
        self.friction_range = friction_range
        # profile_markers' geometry per (profile, alpha, points): a replay draws the same
        # profile in every frame of every lane
        self._profile_geometry: dict = {}

    def _marker(self, frame: str, stamp, ns: str, marker_id: int, kind: int) -> Marker:
        m = Marker()
        m.header.frame_id = frame
        m.header.stamp = stamp
        m.ns = f"{frame}/{ns}"     # RViz and Foxglove key markers by (ns, id): one per lane
        m.id = marker_id
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.lifetime = Duration()
        m.frame_locked = True
        return m

    def profile_markers(self, frame: str, stamp, profile, alpha: float = 1.0,
                        points: int = 200) -> list[Marker]:
        """A terrain profile drawn in the lane's x-z plane: its mean surface as line
        segments coloured by the friction there (the friction patches; blue slippery ...
        red grippy), the band mean +- 2 sigma of the height (translucent grey triangles,
        where sigma > 0) and the band of the friction's +- 2 sigma drawn as the same
        colours just below the surface (ns ``friction_band``, where sigma_mu > 0)."""
        key = (id(profile), alpha, points)
        if key not in self._profile_geometry:
            self._profile_geometry[key] = (profile, self._profile_geometry_of(profile, alpha,
                                                                              points))
        out = []
        for ns, kind, scale, color, pts, colors in self._profile_geometry[key][1]:
            m = self._marker(frame, stamp, ns, 0, kind)
            m.scale.x = scale
            if kind == Marker.TRIANGLE_LIST:
                m.scale.y = m.scale.z = scale
            if color is not None:
                m.color = color
            m.points, m.colors = list(pts), list(colors)
            out.append(m)
        return out

    def _profile_geometry_of(self, profile, alpha: float, points: int) -> list[tuple]:
        """(ns, marker type, scale, colour, points, colours) of each marker of
        :meth:`profile_markers`, computed once per profile."""
        x0, x1 = self.x_range
        xs = np.linspace(x0, x1, points)
        height = profile.evaluate("height_mean", xs)
        sigma = profile.evaluate("height_sigma", xs)
        mu = profile.evaluate("friction_mean", xs)
        sigma_mu = profile.evaluate("friction_sigma", xs)
        out = []
        surface_points, surface_colors = [], []
        for i in range(points - 1):
            colour = friction_color(0.5 * (mu[i] + mu[i + 1]), *self.friction_range)
            colour.a = alpha
            surface_points += [_point((xs[i], height[i])), _point((xs[i + 1], height[i + 1]))]
            surface_colors += [colour, colour]
        out.append(("terrain", Marker.LINE_LIST, 0.04, None, surface_points, surface_colors))
        if np.any(sigma > 0):
            low, high = height - 2 * sigma, height + 2 * sigma
            band_points = []
            for i in range(points - 1):
                a, b = (xs[i], low[i]), (xs[i + 1], low[i + 1])
                c, d = (xs[i + 1], high[i + 1]), (xs[i], high[i])
                band_points += [_point(a), _point(b), _point(c), _point(a), _point(c),
                                _point(d)]
            out.append(("terrain_band", Marker.TRIANGLE_LIST, 1.0,
                        _color(0.7, 0.7, 0.7, 0.35 * alpha), band_points, []))
        if np.any(sigma_mu > 0):
            band_points, band_colors = [], []
            for offset, value in ((0.05, mu - 2 * sigma_mu), (0.08, mu + 2 * sigma_mu)):
                for i in range(points - 1):
                    colour = friction_color(0.5 * (value[i] + value[i + 1]),
                                            *self.friction_range)
                    colour.a = 0.7 * alpha
                    band_points += [_point((xs[i], height[i] - offset)),
                                    _point((xs[i + 1], height[i + 1] - offset))]
                    band_colors += [colour, colour]
            out.append(("friction_band", Marker.LINE_LIST, 0.02, None, band_points,
                        band_colors))
        return out

    def lane(self, frame: str, stamp, q, contact_points, contact_active, *, height: float,
             friction: float, label: str, ghost: bool = False, profile=None) -> list[Marker]:
        """One lane's markers; ``profile``: a terrain profile
        (:class:`~erm_planner.terrain_profile.TerrainProfile`) drawn instead of the flat
        terrain at ``height``."""
        out = []
        alpha = 0.45 if ghost else 1.0
        x0, x1 = self.x_range
        # terrain
        if profile is not None:
            out += self.profile_markers(frame, stamp, profile, alpha)
        else:
            t = self._marker(frame, stamp, "terrain", 0, Marker.CUBE)
            t.pose.position.x, t.pose.position.z = (x0 + x1) / 2, height - 0.025
            t.scale.x, t.scale.y, t.scale.z = x1 - x0, 1.2, 0.05
            t.color = friction_color(friction, *self.friction_range)
            t.color.a = 0.8 * alpha
            out.append(t)
        # goal line
        g = self._marker(frame, stamp, "goal", 0, Marker.LINE_STRIP)
        g.scale.x = 0.03
        g.points = [_point((self.goal_x, height)), _point((self.goal_x, height + 2.0))]
        g.color = _color(0.1, 0.8, 0.1, 0.8)
        out.append(g)
        # robot
        keypoints = self.robot.keypoints(q, self.parameters).T        # K x (x, z)
        display = self.robot.display
        body_color = _color(0.9, 0.9, 0.9, alpha) if ghost else _color(1.0, 0.6, 0.1, 1.0)
        base = self._marker(frame, stamp, "robot", 0, _SHAPES[display.shape])
        base.pose.position.x, base.pose.position.z = (float(keypoints[0][0]),
                                                      float(keypoints[0][1]))
        base.scale.x, base.scale.y, base.scale.z = (float(s) for s in
                                                    display.scale(self.parameters))
        base.color = body_color
        out.append(base)
        if len(keypoints) >= 2:
            line = self._marker(frame, stamp, "robot", 1, Marker.LINE_STRIP)
            line.scale.x = 0.06
            line.points = [_point(p) for p in keypoints]
            line.color = body_color
            out.append(line)
        # contacts
        c = self._marker(frame, stamp, "contacts", 0, Marker.SPHERE_LIST)
        c.scale.x = c.scale.y = c.scale.z = 0.08
        for point, active in zip(contact_points, contact_active):
            c.points.append(_point(point))
            c.colors.append(_color(1.0, 0.1, 0.1, alpha) if active
                            else _color(0.5, 0.5, 0.5, alpha))
        c.color = _color(1.0, 1.0, 1.0, alpha)
        out.append(c)
        # label
        text = self._marker(frame, stamp, "label", 0, Marker.TEXT_VIEW_FACING)
        text.pose.position.x, text.pose.position.z = x0 + 0.2, height + 1.6
        text.scale.z = 0.25
        text.text = label
        text.color = _color(1.0, 1.0, 1.0, 1.0)
        out.append(text)
        return out

    @staticmethod
    def array(markers: list[Marker]) -> MarkerArray:
        return MarkerArray(markers=markers)


def static_transforms(frames: list[tuple[str, float]], parent: str, stamp) -> dict:
    """A tf2_msgs/TFMessage (as a dict, see :mod:`.mcap_io`) placing each frame at
    y = offset in ``parent``."""
    transforms = []
    for child, y in frames:
        transforms.append({
            "header": {"stamp": {"sec": int(stamp.sec), "nanosec": int(stamp.nanosec)},
                       "frame_id": parent},
            "child_frame_id": child,
            "transform": {"translation": {"x": 0.0, "y": float(y), "z": 0.0},
                          "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        })
    return {"transforms": transforms}
