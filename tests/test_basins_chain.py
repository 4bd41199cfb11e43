"""Basin maps of chains: the label (number of deployed modules) agrees with `simulate`."""

import math

import jax.numpy as jnp
import numpy as np

import kresling_jax as kj
from kresling_jax import basins, scenes
from kresling_jax._runtime import programs
from kresling_jax.basins import Contact, Integrator, Kick, Pool
from kresling_jax.basins._designs import prepare_cells
from kresling_jax.basins._solve import _cells_like


def test_four_module_labels_agree_with_simulate():
    deg = np.array([55.0, 59.0])
    comps = np.array([0.225, 0.5, 0.8])
    t1 = 600.0
    bm = basins.basin_map("delta0", np.radians(deg), comps, num_modules=4,
                          integrator=Integrator(t1=t1, rtol=1e-6, atol=1e-8),
                          pool=Pool(lanes=8, partition="none"))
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


def test_kick_parameter_agrees_with_simulate_of_the_same_state():
    """``param="omega2"`` with ``kick_velocity`` is the paper's Fig. 12a/b kick: the map's
    initial full-model state is the preset's (panel contact on, as in the presets), and each
    cell's label (modules deployed) agrees with `simulate` of that state run on past the
    cell's decision time."""
    omegas, comps = [0.3, 0.4], [0.225]
    kick, contact = Kick(velocity=(0.0, 0.0, 0.1)), Contact(stiffness=100.0, thickness=0.02)
    bm = basins.basin_map("omega2", omegas, comps, num_modules=4, kick=kick, contact=contact,
                          integrator=Integrator(t1=600.0), pool=Pool(lanes=8, partition="none"))
    assert bm.model == "full" and np.all(bm.decided)
    designs = basins.design_rows(len(omegas), np.float64, omega2=omegas)
    _, cells = prepare_cells(designs, np.repeat(comps, len(omegas)), np.arange(len(omegas)), n=8,
                             num_modules=4, model="full", kick=kick, contact=contact)
    # The full model's chunk program compiles ahead on a stand-in of the cells' structure.
    like = _cells_like(len(omegas), 4, 13, np.float64)
    assert programs.program_key("chunk", like) == programs.program_key("chunk", cells)
    for k, name in enumerate(("fig12a", "fig12b")):
        sc = scenes.get_scene(name)
        y0 = scenes.initial_state(sc, "full")
        np.testing.assert_allclose(cells.y0[k], y0, atol=1e-14)
        t_dec = float(bm.t_final[k, 0, 0])
        sol = kj.simulate(sc.chain, y0, 1.5 * t_dec, model="full", rtol=1e-8, atol=1e-10,
                          ts=jnp.array([t_dec, 1.5 * t_dec]), max_steps=100_000)
        assert sol.ok
        h = np.abs(np.asarray(sol.module_heights))
        deployed = np.sum(h > float(bm.saddle_height[k, 0]), axis=1)
        assert np.all(deployed == bm.labels[k, 0, 0]), (name, deployed, bm.labels[k, 0, 0])
        # Four modules with contact, ~450 time units at the map's rtol 1e-6: the map's decision
        # time moves by ~0.3 % between jax releases (fig12b: 461.4 on jax 0.10.2, 462.8 on
        # 0.7.2), and the tighter run's energy there is 0.06 % (0.10.2) to 0.3 % (0.7.2) off.
        np.testing.assert_allclose(float(sol.energy[0]), bm.energy_final[k, 0, 0], rtol=5e-3)
