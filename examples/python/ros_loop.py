#!/usr/bin/env python3
"""A formation controller node shaped like an rclpy node, driving simulated robots.

`FormationNode` is what would run on the robot stack: it keeps the latest odometry of
each robot (topic /robotN/odom), and every control period it calls
`formation.ControlLoop.update` and publishes each robot's velocity command
(/robotN/cmd_vel). The ROS calls are isolated in `Bus`: with rclpy,

    odom callback:  node.create_subscription(Odometry, f"/robot{i}/odom", cb, 10)
    publisher:      node.create_publisher(Twist, f"/robot{i}/cmd_vel", 10)
    timer:          node.create_timer(loop.control_period, node.on_timer)
    time:           node.get_clock().now().nanoseconds * 1e-9

and `Odometry`/`Twist` are nav_msgs/geometry_msgs (pose.pose.position.x, twist.twist.
linear.x, twist.twist.angular.z, the yaw from the orientation quaternion). Nothing else
changes. Here `Bus` is an in-process stand-in and `SimRobot` integrates the paper's
dynamic model (7) with the robots' published θ, so the script runs anywhere:

    python examples/python/ros_loop.py [scenario.ron]
"""

import math
import sys
from dataclasses import dataclass

import numpy as np

import formation


@dataclass
class Odometry:
    """What /robotN/odom carries: the pose of the axle centre and the body velocities."""

    x: float  # axle centre [m]
    y: float
    yaw: float  # heading [rad]
    v: float  # forward velocity [m/s]
    w: float  # angular velocity [rad/s]


@dataclass
class Twist:
    """What /robotN/cmd_vel carries: linear.x [m/s] and angular.z [rad/s]."""

    linear_x: float
    angular_z: float


class Bus:
    """Stand-in for the ROS graph: topics as callbacks, one timer."""

    def __init__(self):
        self.subscribers = {}

    def create_subscription(self, topic, callback):
        self.subscribers.setdefault(topic, []).append(callback)

    def publish(self, topic, msg):
        for cb in self.subscribers.get(topic, []):
            cb(msg)


class FormationNode:
    """The controller node: /robotN/odom in, /robotN/cmd_vel out, every control period."""

    def __init__(self, bus, scenario, offsets):
        self.bus = bus
        self.loop = formation.ControlLoop(scenario)
        self.n = self.loop.robots
        self.offsets = offsets  # each robot's a [m]: h is a ahead of the axle centre
        self.states = np.full((self.n, 5), np.nan)  # x, y (of h), psi, u, w
        self.commands = np.zeros((self.n, 2))
        for i in range(self.n):
            bus.create_subscription(f"/robot{i + 1}/odom", lambda msg, i=i: self.on_odom(i, msg))

    def on_odom(self, i, msg):
        a = self.offsets[i]
        # the controller's output point h = centre + a (cos psi, sin psi)
        self.states[i] = (msg.x + a * math.cos(msg.yaw), msg.y + a * math.sin(msg.yaw), msg.yaw, msg.v, msg.w)

    def on_timer(self, now):
        try:
            self.loop.update(now, self.states, out=self.commands)
        except formation.ControlError as e:
            # a refused period (a robot without odometry yet, a stale clock): keep the
            # previous commands, as `formation control` does
            print(f"t = {now:.2f} s: {e}")
            return
        for i, (u, w) in enumerate(self.commands):
            self.bus.publish(f"/robot{i + 1}/cmd_vel", Twist(float(u), float(w)))


class SimRobot:
    """A simulated robot: the dynamic unicycle (7), integrated with RK4 at dt."""

    def __init__(self, bus, i, theta, a, x, y, psi, dt=1e-3):
        self.bus, self.i, self.th, self.a, self.dt = bus, i, np.asarray(theta), a, dt
        # state of (7) at the point h, and the held command
        self.X = np.array([x, y, psi, 0.0, 0.0])
        self.cmd = (0.0, 0.0)
        bus.create_subscription(f"/robot{i + 1}/cmd_vel", self.on_cmd)

    def on_cmd(self, msg):
        self.cmd = (msg.linear_x, msg.angular_z)

    def f(self, X):
        th1, th2, th3, th4, th5, th6 = self.th
        _, _, psi, u, w = X
        u_ref, w_ref = self.cmd
        return np.array(
            [
                u * math.cos(psi) - self.a * w * math.sin(psi),
                u * math.sin(psi) + self.a * w * math.cos(psi),
                w,
                th3 / th1 * w * w - th4 / th1 * u + u_ref / th1,
                -th5 / th2 * u * w - th6 / th2 * w + w_ref / th2,
            ]
        )

    def advance(self, seconds):
        for _ in range(round(seconds / self.dt)):
            X, h = self.X, self.dt
            k1 = self.f(X)
            k2 = self.f(X + h / 2 * k1)
            k3 = self.f(X + h / 2 * k2)
            k4 = self.f(X + h * k3)
            self.X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def publish_odom(self):
        x, y, psi, u, w = self.X
        # odometry reports the axle centre
        self.bus.publish(
            f"/robot{self.i + 1}/odom",
            Odometry(x - self.a * math.cos(psi), y - self.a * math.sin(psi), psi, u, w),
        )


def simulate(sc):
    """Drives the paper's two simulated robots through `FormationNode` for the scenario's
    duration; returns the node and each period's states of (7) at the point h, shape
    (periods, n, 5) (what the robots were at when the node computed its commands)."""
    # the robots of the paper's scenario: Pioneer 3-DX (camera), a = 0.12 m, starts of paper.ron
    theta = formation.robot_preset("pioneer3dx-camera")["theta"]
    starts = [(0.0, -0.3, 0.0), (-1.0, 1.5, 0.0)]
    if sc.robots != len(starts):
        raise SystemExit("this example simulates the paper's two robots; give a two-robot scenario")
    bus = Bus()
    a = [0.12, 0.12]
    robots = [SimRobot(bus, i, theta, a[i], *starts[i]) for i in range(2)]
    node = FormationNode(bus, sc, a)
    T = node.loop.control_period
    history = []
    for k in range(round(sc.duration / T) + 1):
        now = k * T
        for r in robots:
            r.publish_odom()
        history.append([r.X.copy() for r in robots])
        node.on_timer(now)
        for r in robots:
            r.advance(T)
    return node, np.array(history)


def main(path=None):
    sc = formation.Scenario.load(path) if path else formation.Scenario.paper()
    node, _ = simulate(sc)
    err = node.loop.z_des - node.loop.z
    err[3] = (err[3] + math.pi) % (2 * math.pi) - math.pi
    shown = ", ".join(f"{name} {e:.3e}" for name, e in zip(node.loop.states, err))
    print(f"after {sc.duration} s, formation errors z_des - z: {shown}")
    ok = bool(np.all(np.abs(err[:3]) < 0.05) and abs(err[3]) < 0.03)
    print("within the paper's bounds:", ok)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else None))
