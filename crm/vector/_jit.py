"""Compiled step of the batched cross-product (numba; the extra ``crm-rl[fast]``).

:func:`tabular_step` is :meth:`VectorCrossProduct._transition
<crm.vector.VectorCrossProduct>` for its common case -- a :class:`~crm.vector.TabularWorld`
(one successor lookup), a :class:`~crm.vector.TableLabelling` (labels of the next state), a
reward machine without counters, constant rewards and no installed shaping -- as one loop
over the copies, giving the numpy path's arrays value for value (inactive copies included).
It changes nothing: on an input the numpy path refuses (an action out of range, an event mask
outside the table, a missing edge) it returns an error code and the caller runs the numpy
path, which raises the usual error. Only imported when the numba kernels are selected.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def tabular_step(states, actions, action_start, n_actions, next_flat, lf_table, label_of, u,
                 table, edge_target, edge_reward, edge_terminal, steps, max_steps, active,
                 has_active):
    """One step of every copy (``active`` ones, unless ``has_active`` is false: all).

    ``max_steps`` is the time limit (``-1``: none). Returns ``(error, next_states, events,
    labels, edges, next_u, rewards, terminated, truncated, u_after, steps_after)``; ``error``
    is 0, or 1 when the numpy path would raise (nothing else is then meaningful).
    """
    n = len(states)
    next_states = np.empty(n, dtype=np.int64)
    events = np.empty(n, dtype=np.int64)
    labels = np.empty(n, dtype=np.int64)
    edges = np.empty(n, dtype=np.int64)
    next_u = np.empty(n, dtype=np.int64)
    rewards = np.empty(n, dtype=np.float64)
    terminated = np.empty(n, dtype=np.bool_)
    truncated = np.empty(n, dtype=np.bool_)
    u_after = np.empty(n, dtype=np.int64)
    steps_after = np.empty(n, dtype=np.int64)
    n_masks = len(label_of)
    n_rows = table.shape[0]
    for i in range(n):
        a = actions[i] - action_start
        if a < 0 or a >= n_actions:
            return (1, next_states, events, labels, edges, next_u, rewards, terminated,
                    truncated, u_after, steps_after)
        on = (not has_active) or active[i]
        s2 = next_flat[states[i] * n_actions + a] if on else states[i]
        next_states[i] = s2
        ev = lf_table[s2]
        if ev < 0 or ev >= n_masks:
            return (1, next_states, events, labels, edges, next_u, rewards, terminated,
                    truncated, u_after, steps_after)
        events[i] = ev
        lab = label_of[ev]
        labels[i] = lab
        e = 0
        if on:
            if u[i] < 0 or u[i] >= n_rows:
                return (1, next_states, events, labels, edges, next_u, rewards, terminated,
                        truncated, u_after, steps_after)
            e = table[u[i], lab]
            if e < 0:
                return (1, next_states, events, labels, edges, next_u, rewards, terminated,
                        truncated, u_after, steps_after)
        edges[i] = e
        nu = edge_target[e]
        next_u[i] = nu
        rewards[i] = edge_reward[e]
        st = steps[i] + 1
        terminated[i] = on and edge_terminal[e]
        truncated[i] = on and max_steps >= 0 and st >= max_steps
        u_after[i] = nu if on else u[i]
        steps_after[i] = st if on else steps[i]
    return (0, next_states, events, labels, edges, next_u, rewards, terminated, truncated,
            u_after, steps_after)
