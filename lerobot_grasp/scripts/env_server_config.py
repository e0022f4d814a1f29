"""``lerobot-grasp-env-server-config``: the ``lerobot-env-server`` YAML that serves a lerobot_grasp env.

``lerobot-eval --env.type=grasp_cube --env.server.endpoint=...`` checks that the server runs the
env its ``--env.*`` flags describe (fps, action/state names, features; options only warn). This
writes the server config from the same env config, so the two always agree::

    lerobot-grasp-env-server-config --env.type=grasp_cube --output=outputs/grasp_cube_server.yaml
    lerobot-env-server --config_path=outputs/grasp_cube_server.yaml
    lerobot-eval --env.type=grasp_cube --env.server.endpoint=tcp/127.0.0.1:7448 --policy.type=grasp_expert ...

The simulator is this installed package's own ``envs/lerobot_sim/env.py`` (LeRobot's ``envhub``
integration with a local folder), so the YAML sets ``trust_remote_code: true``: the code it runs is
this package's.  ``lerobot-env-server`` reads no plugins: nothing else is needed on its side.
"""


import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

from lerobot_grasp.scripts import default_env, run_cli


def _grasp_cube():
    from lerobot_grasp.envs.configs import GraspCubeEnv

    return GraspCubeEnv()


@dataclass
class EnvServerYamlConfig:
    #: The env to serve, with the options the clients will pass (``--env.action_mode``, ``--env.curriculum_level``...).
    env: EnvConfig = field(default_factory=_grasp_cube)
    #: Where to write the YAML.
    output: Path = Path("outputs/env_server.yaml")
    #: Zenoh endpoint(s) the server listens on.
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:7448"])
    #: Name clients find the server under (LeRobot's clients default to the env type).
    deployment: str | None = None
    #: Most envs one session may run (``--eval.batch_size`` of a client).
    max_envs: int = 32


def server_yaml(env_cfg, listen: list[str], deployment: str | None = None, max_envs: int = 32) -> dict:
    """The ``lerobot-env-server`` config (a dict, YAML-ready) serving ``env_cfg``."""
    settings = env_cfg.sim_settings()
    kwargs = dict(settings["kwargs"])
    trust = bool(kwargs.pop("trust_remote_code", False))
    plain = lambda v: {k: plain(x) for k, x in v.items()} if isinstance(v, dict) else (  # noqa: E731
        [plain(x) for x in v] if isinstance(v, (list, tuple)) else v)
    # No `fps`: the server takes it from the package's own sim_settings (an int). Read from a YAML it becomes
    # a float, which LeRobot 0.7.1's env-server client hands to PyAV as the eval video rate (and PyAV refuses).
    sim = {key: plain(settings[key]) for key in ("type", "task", "control_mode", "semantics", "state_names",
                                                  "action_names", "robot_type", "features")}
    sim["kwargs"] = plain(kwargs)
    out = {"sim": sim, "deployment": deployment or env_cfg.type, "max_envs": max_envs,
           "zenoh": {"listen_endpoints": list(listen)}}
    if trust:
        out["trust_remote_code"] = True
    return out


@parser.wrap()
def env_server_config_cli(cfg: EnvServerYamlConfig) -> Path:
    import yaml

    data = server_yaml(cfg.env, cfg.listen, cfg.deployment, cfg.max_envs)
    cfg.output.parent.mkdir(parents=True, exist_ok=True)
    cfg.output.write_text(yaml.safe_dump(data, sort_keys=False))
    sim = data["sim"]
    print(f"{cfg.output}: serves --env.type={cfg.env.type} ({sim['task']}, {sim['semantics']}, {len(sim['action_names'])}-D "
          f"action) as deployment {data['deployment']!r} on {', '.join(cfg.listen)}\n"
          f"  lerobot-env-server --config_path={cfg.output}")
    return cfg.output


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    import lerobot_grasp.plugin  # noqa: F401  (env types)

    run_cli("lerobot-grasp-env-server-config", env_server_config_cli, default_env=default_env)


if __name__ == "__main__":
    main()
