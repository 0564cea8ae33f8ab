"""The response cache: record once, replay exactly and offline, never call the model on a replay."""

from __future__ import annotations

import json

import pytest

from tsnav.llm.cache import CacheMiss, ResponseCache, cache_key

MESSAGES = [
    {"role": "system", "content": "Answer with JSON only."},
    {"role": "user", "content": "Candidates:\n0: ahead, 2.0 m away: a door"},
]


class Model:
    """A tiny stand-in for the raw chat call: it counts how often it is called."""

    def __init__(self, text='{"choice": 0}'):
        self.text = text
        self.calls = 0

    def __call__(self):
        self.calls += 1
        return {"text": f"{self.text} #{self.calls}", "input_tokens": 10, "output_tokens": 3}


def test_record_then_replay_gives_the_same_text_without_calls(tmp_path):
    model = Model()
    recorder = ResponseCache(tmp_path, "record")
    recorded = recorder.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model)
    assert model.calls == 1
    replayer = ResponseCache(tmp_path, "replay")
    again = Model()
    assert replayer.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, again) == recorded
    assert again.calls == 0 and replayer.hits == 1


def test_a_replay_miss_names_the_key_and_never_calls(tmp_path):
    model = Model()
    cache = ResponseCache(tmp_path, "replay")
    key = cache_key("openai", "gemma", "now@1:abcd1234", MESSAGES)
    with pytest.raises(CacheMiss, match=key) as info:
        cache.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model)
    assert info.value.key == key and model.calls == 0 and cache.misses == 1
    assert not list(tmp_path.iterdir())  # a replay writes nothing


def test_the_store_persists_across_reopening_and_appends(tmp_path):
    model = Model()
    first = ResponseCache(tmp_path, "record")
    a = first.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model)
    second = ResponseCache(tmp_path, "record")  # reopened: appends, keeps the earlier record
    other = [*MESSAGES, {"role": "user", "content": "Answer again."}]
    b = second.fetch("openai", "gemma", "now@1:abcd1234", other, model)
    (path,) = tmp_path.iterdir()
    assert path.name == "openai__gemma.jsonl" and len(path.read_text().splitlines()) == 2
    with path.open("a") as f:
        f.write('{"key": "torn')  # a crashed writer's last line is skipped on reopening
    replay = ResponseCache(tmp_path, "replay")
    assert replay.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model) == a
    assert replay.fetch("openai", "gemma", "now@1:abcd1234", other, model) == b
    assert model.calls == 2


def test_prompt_ids_models_and_backends_do_not_collide(tmp_path):
    model = Model()
    cache = ResponseCache(tmp_path, "record")
    v1 = cache.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model)
    v2 = cache.fetch("openai", "gemma", "now@2:ef567890", MESSAGES, model)
    assert v1 != v2 and model.calls == 2
    keys = {
        cache_key("openai", "gemma", "now@1:abcd1234", MESSAGES),
        cache_key("openai", "gemma", "now@2:ef567890", MESSAGES),
        cache_key("openai", "gpt-5", "now@1:abcd1234", MESSAGES),
        cache_key("other", "gemma", "now@1:abcd1234", MESSAGES),
    }
    assert len(keys) == 4
    replay = ResponseCache(tmp_path, "replay")
    assert replay.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model) == v1
    assert replay.fetch("openai", "gemma", "now@2:ef567890", MESSAGES, model) == v2
    with pytest.raises(CacheMiss):
        replay.fetch("openai", "gpt-5", "now@1:abcd1234", MESSAGES, model)
    stored = [json.loads(line) for line in (tmp_path / "openai__gemma.jsonl").read_text().splitlines()]
    assert [r["prompt"] for r in stored] == ["now@1:abcd1234", "now@2:ef567890"]


def test_off_calls_through_and_stores_nothing(tmp_path):
    model = Model()
    cache = ResponseCache(tmp_path / "store", "off")
    assert cache.fetch("openai", "gemma", "p", MESSAGES, model) != cache.fetch(
        "openai", "gemma", "p", MESSAGES, model
    )
    assert model.calls == 2 and not (tmp_path / "store").exists()
    with pytest.raises(ValueError, match="unknown cache mode"):
        ResponseCache(tmp_path, "sometimes")


def test_a_corrupt_cache_file_keeps_its_good_records_and_says_what_it_skipped(tmp_path, caplog):
    model = Model()
    recorded = ResponseCache(tmp_path, "record").fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model)
    (path,) = tmp_path.iterdir()
    good = path.read_bytes()
    path.write_bytes(b"\xff\xfe\x00garbage\n" + good + b"[1, 2]\n")  # binary junk, a record, a non-record
    with caplog.at_level("WARNING", logger="tsnav.llm.cache"):
        replay = ResponseCache(tmp_path, "replay")
        assert replay.fetch("openai", "gemma", "now@1:abcd1234", MESSAGES, model) == recorded
    assert model.calls == 1
    assert any(
        "skipped 2 unreadable line(s)" in r.getMessage() and str(path) in r.getMessage()
        for r in caplog.records
    )
