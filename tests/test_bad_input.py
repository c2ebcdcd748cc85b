"""Bad arguments to the library give a one-line error naming the value, before any compile."""
from __future__ import annotations

import jax
import jax.stages
import jax.numpy as jnp
import pytest

from jaxmvd import Config, train

CFG = Config.paper("pendulum", "mvd", num_seeds=1, num_repeats=1, epochs=2, rbf_per_dim=5)


@pytest.mark.parametrize("kwargs, exc, words", [
    (dict(cfg={}), TypeError, "jaxmvd.Config"),
    (dict(key="abc"), ValueError, "key='abc'"),
    (dict(key=jnp.ones(2)), ValueError, "key=Array"),
    (dict(key=jnp.zeros((3,), jnp.uint32)), ValueError, "key="),
    (dict(env=object()), ValueError, "not a brax Env"),
    (dict(devices=[]), ValueError, "devices=[]"),
    (dict(chunk_epochs="x"), ValueError, "chunk_epochs='x'"),
    (dict(chunk_epochs=0), ValueError, "chunk_epochs=0"),
])
def test_bad_arguments_fail_fast_with_one_line(kwargs, exc, words, monkeypatch):
    cfg = kwargs.pop("cfg", CFG)
    key = kwargs.pop("key", jax.random.key(0))
    compiled = []   # the executor's programs are compiled through Lowered.compile

    def compile(self, *args, **kw):
        compiled.append(self)
        raise AssertionError("a program was compiled before the argument was refused")
    monkeypatch.setattr(jax.stages.Lowered, "compile", compile)
    with pytest.raises(exc) as err:
        train(cfg, key, **kwargs)
    assert compiled == []                          # nothing was compiled
    assert words in str(err.value) and "\n" not in str(err.value)


def test_int_seed_is_the_typed_key_of_that_seed():
    a = train(CFG, 7)
    b = train(CFG, jax.random.key(7))
    assert (a.returns == b.returns).all()
