"""Compiled inner loops of the batched tabular agents (numba; the extra ``crm-rl[fast]``).

Each kernel here is one per-step piece of :mod:`crm.agents.batched` or
:mod:`crm.agents.batched_hrm` written as a loop over the runs, doing the numpy path's float64
operations in the numpy path's order (no ``fastmath``: no fused multiply-add, no reordered
sums), so that a run's Q tables and curves are the numpy path's bit for bit. Randomness stays
in numpy: the callers peek the uniforms of :class:`~crm.vector.CopyStreams` as the numpy path
does, pass them in, and advance the streams by what a kernel says each run used.

Shared semantics (the numpy helpers they replace):

* greedy pick (:func:`~crm.agents.batched.pick_ties`): the row maximum, the number of
  columns equal to it, and the ``int(u * ties)``-th of them;
* tabular update: ``new = old + lr * ((reward + gamma * bootstrap) - old)``, every read of a
  run's table before any write of that run's step (the numpy path reads all cells first).

Only imported when the numba kernels are selected (``kernels="numba"``, or ``"auto"`` with
numba installed).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# ----------------------------------------------------------------------------- greedy picks


@njit(cache=True, inline="always")
def _pick(values: np.ndarray, start: int, width: int, u: float) -> tuple[int, bool]:
    """``pick_ties`` of ``values[start:start + width]``: (choice, several ties)."""
    best = values[start]
    for i in range(1, width):
        v = values[start + i]
        if v > best:
            best = v
    count = 0
    for i in range(width):
        if values[start + i] == best:
            count += 1
    j = np.int64(u * np.float64(count))
    seen = 0
    choice = 0
    for i in range(width):
        if values[start + i] == best:
            if seen == j:
                choice = i
                break
            seen += 1
    return choice, count > 1


@njit(cache=True, inline="always")
def _row_max(values: np.ndarray, start: int, width: int) -> float:
    best = values[start]
    for i in range(1, width):
        v = values[start + i]
        if v > best:
            best = v
    return best


@njit(cache=True)
def q_act(qf, rows, n_a, u, epsilon, active, has_active):
    """Q-learning's epsilon-greedy action of every run (``BatchedQLearningAgent._act``).

    ``qf`` is the flat Q tables, ``rows`` each run's row ``Q[run, g, k]`` (``n_a``-wide
    rows), ``u`` the peeked uniforms ``(n, 2)`` (``(n, 1)`` when ``epsilon`` is 0), ``active``
    the runs that act (all unless ``has_active``). Returns ``(actions, used)``: the actions
    and the uniforms each run used.
    """
    n = len(rows)
    action = np.empty(n, dtype=np.int64)
    used = np.zeros(n, dtype=np.int64)
    tie = 1 if epsilon else 0
    for i in range(n):
        greedy, several = _pick(qf, rows[i] * n_a, n_a, u[i, tie])
        if epsilon:
            explore = u[i, 0] < epsilon
            if explore:
                action[i] = np.int64(u[i, 1] * np.float64(n_a))
            else:
                action[i] = greedy
            used[i] = 2 if (explore or several) else 1
        else:
            action[i] = greedy
            used[i] = 1 if several else 0
        if has_active and not active[i]:
            used[i] = 0
    return action, used


# ----------------------------------------------------------------------------- Q-learning


@njit(cache=True)
def q_update(qf, n_a, rows, a, rows2, r, terminated, active, has_active, lr, gamma):
    """Q-learning's update (``BatchedQLearningAgent._update``), in place on ``qf``."""
    for i in range(len(rows)):
        if has_active and not active[i]:
            continue
        live = np.float64(1 - np.int64(terminated[i]))
        bootstrap = _row_max(qf, rows2[i] * n_a, n_a) * live
        cell = rows[i] * n_a + a[i]
        old = qf[cell]
        qf[cell] = old + lr * ((r[i] + gamma * bootstrap) - old)


@njit(cache=True)
def crm_update(qf, n_a, stride, runs_g, g, g2, a, labels, ks, next_ids, rewards, reward_rows,
               live, valid, check_valid, active, has_active, lr, gamma, buf):
    """Counterfactual Q-learning's update of every run's rows, reward machines (no
    counters) and constant rewards (``BatchedCounterfactualQLearningAgent._update``).

    ``ks`` holds the rows' configurations; ``next_ids``, ``live`` and ``valid``, per label
    and row, the next configuration, ``1 - done`` and whether the row updates (read when
    ``check_valid``); ``rewards``, per (kind of run and) label and row, the reward: run ``i``
    reads row ``reward_rows[i] + labels[i]``. ``buf`` is scratch of ``len(ks)`` floats (the
    new values, written after every read of the run's table).
    """
    m = len(ks)
    for i in range(len(g)):
        if has_active and not active[i]:
            continue
        lab = labels[i]
        base = (runs_g[i] + g[i]) * stride
        base2 = (runs_g[i] + g2[i]) * stride
        rrow = reward_rows[i] + lab
        for j in range(m):
            k2 = next_ids[lab, j]
            if check_valid and k2 < 0:
                k2 = 0
            bootstrap = _row_max(qf, (base2 + k2) * n_a, n_a) * np.float64(live[lab, j])
            old = qf[(base + ks[j]) * n_a + a[i]]
            buf[j] = old + lr * ((rewards[rrow, j] + gamma * bootstrap) - old)
        for j in range(m):
            if check_valid and not valid[lab, j]:
                continue
            qf[(base + ks[j]) * n_a + a[i]] = buf[j]


# ----------------------------------------------------------------------------- HRM


@njit(cache=True)
def hrm_need(running, start_k, k, active, has_active, n_opts, need, has):
    """Which runs choose an option now (``need``) and which of them have one (``has``),
    written in place; returns ``(any need, any has)``.
    """
    any_need = False
    any_has = False
    for i in range(len(k)):
        x = (not running[i]) or start_k[i] != k[i]
        if has_active and not active[i]:
            x = False
        need[i] = x
        h = x and n_opts[k[i]] > 0
        has[i] = h
        any_need |= x
        any_has |= h
    return any_need, any_has


@njit(cache=True)
def _best_option_value(cf, row, opts, k, width):
    """The controller's highest value over the ``width`` options of ``k`` (``width >= 1``),
    read from the flat controller ``cf`` at ``row``.
    """
    best = cf[row + opts[k, 0]]
    for c in range(1, width):
        v = cf[row + opts[k, c]]
        if v > best:
            best = v
    return best


@njit(cache=True)
def hrm_start(need, has, g, k, option, running, start_k, start_g, acc, disc, cf, runs_g, n_o,
              opts, n_opts, u, epsilon, with_u):
    """The runs in ``need`` start an option: the controller's epsilon-greedy choice among
    the options of ``k`` for those in ``has`` (``u``: their peeked uniforms, read when
    ``with_u``), none (``-1``) for the others; the option state arrays are updated in place.
    Returns the uniforms each run used.
    """
    n = len(g)
    used = np.zeros(n, dtype=np.int64)
    tie = 1 if epsilon else 0
    for i in range(n):
        if not need[i]:
            continue
        ki = k[i]
        if with_u and has[i]:
            width = n_opts[ki]
            row = (runs_g[i] + g[i]) * n_o
            best = _best_option_value(cf, row, opts, ki, width)
            count = 0
            for c in range(width):
                if cf[row + opts[ki, c]] == best:
                    count += 1
            jt = np.int64(u[i, tie] * np.float64(count))
            seen = 0
            greedy = 0
            for c in range(width):
                if cf[row + opts[ki, c]] == best:
                    if seen == jt:
                        greedy = c
                        break
                    seen += 1
            several = count > 1
            if epsilon:
                explore = u[i, 0] < epsilon
                choice = np.int64(u[i, 1] * np.float64(width)) if explore else greedy
                used[i] = 2 if (explore or several) else 1
            else:
                choice = greedy
                used[i] = 1 if several else 0
            if choice > opts.shape[1] - 1:
                choice = opts.shape[1] - 1
            option[i] = opts[ki, choice]
        else:
            option[i] = -1
        running[i] = True
        start_k[i] = ki
        start_g[i] = g[i]
        acc[i] = 0.0
        disc[i] = 1.0
    return used


@njit(cache=True)
def hrm_option_act(option, g, runs, n_o, n_ground, n_a, pf, u, epsilon, active, has_active):
    """Each run's action: its option's epsilon-greedy action (a uniform one without an
    option). Returns ``(actions, used)``.
    """
    n = len(g)
    action = np.empty(n, dtype=np.int64)
    used = np.zeros(n, dtype=np.int64)
    tie = 1 if epsilon else 0
    for i in range(n):
        o = option[i]
        row = (runs[i] * n_ground + g[i]) * n_o + max(o, 0)
        greedy, several = _pick(pf, row * n_a, n_a, u[i, tie])
        if epsilon:
            explore = u[i, 0] < epsilon
            a = np.int64(u[i, 1] * np.float64(n_a)) if explore else greedy
            us = 2 if (explore or several) else 1
        else:
            a = greedy
            us = 1 if several else 0
        if o < 0:
            a = np.int64(u[i, 0] * np.float64(n_a))
            us = 1
        action[i] = a
        used[i] = 0 if (has_active and not active[i]) else us
    return action, used


@njit(cache=True)
def hrm_learn_options(pf, g, a, g2, labels, next_u, start_of, possible, left_o, gain,
                      gain_rows, ok_o, check_ok, possible_next, n_states, run_o_g, n_ground,
                      n_a, active, has_active, lr, gamma):
    """Every option's off-policy update on one step, constant option rewards and no ground
    termination (``BatchedHRMAgent._learn_options``' common case), in place on ``pf``
    (the flat option policies, ``(runs, ground states, options, actions)``) and
    ``possible`` (the start states possible next).
    """
    n_o = len(start_of)
    n_starts = possible.shape[1]
    for i in range(len(g)):
        if has_active and not active[i]:
            continue
        lab = labels[i]
        grow = gain_rows[i] + lab
        for o in range(n_o):
            if not possible[i, start_of[o]]:
                continue
            if check_ok and not ok_o[lab, o]:
                continue
            base = run_o_g[i, o]  # the row of (run, option, s) is base + s * n_o
            if left_o[lab, o]:
                bootstrap = 0.0
            else:
                bootstrap = _row_max(pf, (base + g2[i] * n_o) * n_a, n_a)
            target = gain[grow, o] + gamma * bootstrap
            cell = (base + g[i] * n_o) * n_a + a[i]
            old = pf[cell]
            pf[cell] = old + lr * (target - old)
        prow = lab * n_states + next_u[i]
        for s in range(n_starts):
            possible[i, s] = possible_next[prow, s]


# ----------------------------------------------------------------------------- per-step glue


@njit(cache=True)
def shaped_rewards(unshaped, phi, phi_rows, u, next_u, ground_terminated, gamma):
    """Reward machines' shaped rewards (``BatchedQLearningAgent._rewards``): ``unshaped +
    (gamma * Phi(next) - Phi(now))`` per run, ``Phi(next)`` 0 after a ground termination.
    """
    n = len(u)
    out = np.empty(n)
    for i in range(n):
        now = phi[phi_rows[i] + u[i]]
        after = 0.0 if ground_terminated[i] else phi[phi_rows[i] + next_u[i]]
        out[i] = unshaped[i] + (gamma[i] * after - now)
    return out


@njit(cache=True)
def tally(ret, unshaped, length, taken, r, task_r, active, has_active, terminated, truncated):
    """``learn``'s per-step sums, in place (returns, unshaped returns, lengths, steps
    taken; inactive runs add 0), and the runs whose episode ended: ``(any, done)``.
    """
    n = len(ret)
    done = np.empty(n, dtype=np.bool_)
    any_done = False
    for i in range(n):
        on = (not has_active) or active[i]
        ret[i] = ret[i] + (r[i] if on else 0.0)
        unshaped[i] = unshaped[i] + (task_r[i] if on else 0.0)
        if on:
            length[i] += 1
            taken[i] += 1
        d = terminated[i] or truncated[i]
        done[i] = d
        any_done |= d
    return any_done, done


@njit(cache=True)
def hrm_accumulate(acc, disc, running, active, has_active, r, gamma, k, k2, terminated,
                   closing):
    """The running options' discounted reward and discount (``BatchedHRMAgent._learn``), in
    place, and the runs whose option ends now (``closing``, in place); returns whether any.
    """
    any_closing = False
    for i in range(len(acc)):
        on = running[i] and ((not has_active) or active[i])
        if on:
            acc[i] = acc[i] + disc[i] * r[i]
            disc[i] = disc[i] * gamma
        c = on and (k2[i] != k[i] or terminated[i])
        closing[i] = c
        any_closing |= c
    return any_closing


@njit(cache=True)
def hrm_close(closing, option, acc, disc, terminated, n_opts, opts, k2, g2, start_g, cf,
              runs_g, n_o, lr, running):
    """The controller's SMDP update of the options that end (``BatchedHRMAgent._close``):
    ``target = acc (+ disc * max over the options of k2 at g2, unless terminated)``, in place
    on ``cf`` (the flat controller); the closing runs stop running (``running``, in place).
    """
    for i in range(len(closing)):
        if not closing[i]:
            continue
        o = option[i]
        if o >= 0:
            target = acc[i]
            kk = k2[i]
            width = n_opts[kk]
            if not terminated[i] and width > 0:
                row = (runs_g[i] + g2[i]) * n_o
                target = target + disc[i] * _best_option_value(cf, row, opts, kk, width)
            cell = (runs_g[i] + start_g[i]) * n_o + o
            old = cf[cell]
            cf[cell] = old + lr * (target - old)
        running[i] = False
