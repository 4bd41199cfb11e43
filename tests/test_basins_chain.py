"""Basin maps of chains: the label (number of deployed modules) agrees with `simulate`."""

import math

import jax.numpy as jnp
import numpy as np

import kresling_jax as kj
from kresling_jax import basins, scenes


def test_four_module_labels_agree_with_simulate():
    deg = np.array([55.0, 59.0])
    comps = np.array([0.225, 0.5, 0.8])
    t1 = 600.0
    bm = basins.basin_map("delta0", np.radians(deg), comps, num_modules=4, t1=t1, rtol=1e-6,
                          atol=1e-8, lanes=8, partition="none")
    labels = np.asarray(bm.labels_2d())
    assert labels.shape == (2, 3)
    assert np.all(labels >= 0), "every cell of this small map is decided by t1"
    assert np.all(labels <= 4)
    checked = 0
    for i, d in enumerate(deg):
        h_s = float(np.asarray(bm.saddle_height).reshape(2, -1)[i, 0])
        for k, c in enumerate(comps):
            ch = kj.chain(kj.module(delta0=math.radians(d)), num_modules=4)
            sc = scenes.scene(ch, float(c), t1=t1, num_saves=2)
            run = scenes.run_scene(sc, rtol=1e-8, atol=1e-10)
            assert run.solution.ok
            heights = np.abs(np.asarray(run.solution.final_module_heights))
            # Once decided, no module can cross the saddle any more: at t1 each module sits in
            # the well the map counted it in.
            assert int(np.sum(heights > h_s)) == labels[i, k], (d, c, heights, h_s)
            checked += 1
    assert checked == 6
    # The map is not trivial: some cells deploy fully and some keep modules compressed.
    assert labels.max() == 4 and labels.min() < 4
