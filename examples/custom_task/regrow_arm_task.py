"""A planar two-link arm as a regrow task: reach any point of the arm's workspace and stop
there. The model is the package's own; regrow's MujocoTask does the rest."""

from regrow.core.envs.mujoco_task import Goal, MujocoTask

ARM = """<mujoco model="planar_arm">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0"/>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 0 1" damping="0.05"/>
      <geom type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" mass="0.1"/>
      <body name="fore" pos="0.12 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1" range="-2.6 2.6" damping="0.05"/>
        <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.1"/>
        <site name="hand" pos="0.1 0 0" size="0.012"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="shoulder" gear="0.2" ctrlrange="-1 1"/>
    <motor joint="elbow" gear="0.2" ctrlrange="-1 1"/>
  </actuator>
</mujoco>"""


def make(epsilon: float = 0.03, nthread: int | None = None) -> MujocoTask:
    """f_g is the hand's (x, y); success is the hand within ``epsilon`` of the goal, moving
    slower than 0.3 m/s. The seed is the arm stretched out (qpos0); uniform states span
    the shoulder's full turn and the elbow's range."""
    return MujocoTask(ARM, name="PlanarArm", goal=Goal.site("hand", "xy"), epsilon=epsilon,
                      success_speed=0.3, frame_skip=2, horizon=50, nthread=nthread)
