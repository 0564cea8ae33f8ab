from pathlib import Path

import pytest

from tsnav.kernel.config import ConfigError, TsnavConfig, as_dict, load, to_toml

DOC = Path(__file__).resolve().parents[2] / "docs" / "CONFIGURATION.md"


def test_defaults_are_the_embedded_ones():
    cfg = load(env={})
    assert cfg == TsnavConfig()
    assert cfg.bus.connect == ("tcp/127.0.0.1:7447",) and cfg.sim.sensors.rgb_size == 224


def test_layers_apply_in_order(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[bus]\nnamespace = "file"\n[sim]\nworkers = 2\n[sim.sensors]\nrgb_size = 64\n')
    cfg = load(f, env={})
    assert (cfg.bus.namespace, cfg.sim.workers, cfg.sim.sensors.rgb_size) == ("file", 2, 64)
    env = {"TSNAV__BUS__NAMESPACE": "env", "TSNAV__SIM__WORKERS": "3", "OTHER": "x"}
    cfg = load(f, env=env)
    assert (cfg.bus.namespace, cfg.sim.workers) == ("env", 3)
    cfg = load(f, ["bus.namespace=cli"], env=env, flags={"sim.workers": 5, "bus.connect": None})
    assert (cfg.bus.namespace, cfg.sim.workers, cfg.sim.sensors.rgb_size) == ("cli", 5, 64)
    assert cfg.bus.connect == ("tcp/127.0.0.1:7447",)  # a None flag leaves the value alone


def test_config_file_from_the_environment(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[up]\nrestart_limit = 7\n")
    assert load(env={"TSNAV_CONFIG": str(f)}).up.restart_limit == 7


def test_lists_and_strings_from_the_environment():
    cfg = load(
        env={
            "TSNAV__BUS__CONNECT": '["tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447"]',
            "TSNAV__BUS__MODE": "client",
        }
    )
    assert cfg.bus.connect == ("tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447") and cfg.bus.mode == "client"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[bus]\nnamspace = 'x'\n", "unknown key 'namspace'"),
        ("[sim]\nworkers = 'four'\n", "sim.workers must be int"),
        ("[sim]\nworkers = true\n", "not a boolean"),
        ("[bus\n", "not valid TOML"),
        ("bus = 3\n", "config.bus must be a table"),
    ],
)
def test_bad_files_are_named(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=message) as err:
        load(f, env={})
    assert "bad.toml" in str(err.value)


def test_a_value_that_cannot_be_used_names_where_it_came_from(tmp_path):
    with pytest.raises(
        ConfigError, match=r"multisample must be 0-16.*\(from --set sim.sensors.multisample=-1\)"
    ):
        load(overrides=["sim.sensors.multisample=-1"], env={})
    with pytest.raises(ConfigError, match=r"views must be at least 1.*\$TSNAV__SIM__SENSORS__VIEWS"):
        load(env={"TSNAV__SIM__SENSORS__VIEWS": "0"})
    f = tmp_path / "hfov.toml"
    f.write_text("[sim.sensors]\nhfov = 180.0\n")
    with pytest.raises(ConfigError, match=r"hfov must be between 0 and 180.*hfov\.toml"):
        load(f, env={})


def test_bad_overrides():
    with pytest.raises(ConfigError, match=r"section\.key=value"):
        load(overrides=["workers"], env={})
    with pytest.raises(ConfigError, match="cannot read config file"):
        load("/no/such/file.toml", env={})


def test_toml_round_trips_and_the_document_lists_every_key(tmp_path):
    text = to_toml(TsnavConfig())
    f = tmp_path / "all.toml"
    f.write_text(text)
    assert load(f, env={}) == TsnavConfig()
    assert text in DOC.read_text(), "docs/CONFIGURATION.md is out of date: regenerate its key list"

    def keys(d, prefix=""):
        for k, v in d.items():
            yield from keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]

    assert len(list(keys(as_dict(TsnavConfig())))) >= 25
