"""``pool.built_once``: the one cache of jitted programs keeps the most recently used."""

from __future__ import annotations

from jaxvis.batch import pool


def test_built_once_keeps_the_most_recently_used_programs(monkeypatch):
    monkeypatch.setattr(pool, "_BUILT", type(pool._BUILT)())
    builds = []

    def get(key):
        return pool.built_once(("test", key), lambda: builds.append(key) or object())

    first = get(0)
    assert get(0) is first and builds == [0]  # built once, then the same object
    for k in range(1, pool.BUILT_MAX):
        get(k)
    get(0)  # 0 is now the most recently used: 1 is the oldest
    get(pool.BUILT_MAX)  # one more than the cache holds: 1 goes
    assert len(pool._BUILT) == pool.BUILT_MAX
    assert get(0) is first
    n = len(builds)
    get(1)
    assert builds[n:] == [1]  # built again
    pool.forget_built()
    assert not pool._BUILT
