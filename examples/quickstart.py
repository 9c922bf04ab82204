# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # aerobat: quick start
#
# Load a design, plot its wingbeat, fly it, read the load cell, run a short optimisation,
# animate the flight and fly the seed's pitch stabiliser through the Gymnasium environment.
#
# This file is a notebook in jupytext's percent format, so it diffs as code: open it in
# Jupyter with jupytext (`jupytext --to notebook examples/quickstart.py`), run it cell by cell
# in VS Code, or end to end with `python examples/quickstart.py` (a test does, so it cannot
# rot). It needs the optional extras: `pip install -e '.[anim,gym]'`. Everything it writes
# goes to `quickstart_out/` (or `$AEROBAT_QUICKSTART_OUT`). The first run of a new install
# compiles the flight kernel (2–3 minutes); after that it takes about half a minute.

# %%
import math
import os
from pathlib import Path

import numpy as np

OUT = Path(os.environ.get("AEROBAT_QUICKSTART_OUT", "quickstart_out"))
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## 1. A design
#
# A kinetic-sculpture (KS) design is data: links, joints, loops, cranks and the four
# length-adjustable links (FDCs) with their bounds. Two ship with the package.

# %%
from aerobat.design import load_design, shipped_designs

design = load_design("mimic")
print("shipped designs:", shipped_designs())
for name, f in design.fdcs.items():
    print(f"FDC {name}: nominal {f.nominal_mm:g} mm, bounds {f.min_mm:g}–{f.max_mm:g} mm")

# %% [markdown]
# ## 2. Its wingbeat (seed Fig. 2C)

# %%
from aerobat import analysis
from aerobat.plots import save_figure, wingbeat_figure

wl = analysis.wing_linkages(design)
sweep = analysis.sweep_wing(wl)  # one crank revolution at nominal FDCs, 1° steps
summary = analysis.sweep_summary(sweep)
print("shoulder range (deg):", np.round(summary["shoulder_deg"], 1))
print("elbow range (deg):   ", np.round(summary["elbow_deg"], 1))
save_figure(wingbeat_figure(sweep), OUT / "wingbeat.png")

# %% [markdown]
# ## 3. Fly it
#
# One second from rest at the seed's conditions (wind −2 m/s along x, 10 Hz), starting at a
# pitch of 33° nose-down, open loop. A `Trajectory` holds named arrays in SI units
# (`aerobat.flight.DATASETS`).

# %%
from aerobat.design.settings import Settings
from aerobat.flight import simulate

settings = Settings().with_overrides(sim={"t_end_s": 1.0, "pitch_deg": 33})
traj = simulate(design, settings)
print(traj.status, f"{traj.wall_time_s:.2f} s of wall time")
print("pitch at the end (deg):", round(math.degrees(traj["pitch"][-1]), 2))
print("velocity at the end (m/s, W):", np.round(traj["v_W"][-1], 3))
traj.save(OUT / "flight.h5", overwrite=True)
traj.plot(OUT / "flight.png")

# %% [markdown]
# ## 4. The load cell
#
# The bench test: the body clamped at a pitch, the wings flapping in the wind, the aero
# force and moment averaged over whole wingbeats.

# %%
from aerobat.loadcell import loadcell

cell = loadcell(design, settings, pitch_deg=33, beats=3, spinup_beats=3)
print(f"lift {cell.lift_N:.3f} N, thrust {cell.thrust_N:.3f} N, weight {cell.weight_N:.3f} N")
print(f"pitch moment {cell.moment_B[1]:+.5f} N m (positive nose-down)")

# %% [markdown]
# ## 5. A short optimisation (seed eq. 21)
#
# The seed's gait problem — constant FDC references and the initial pitch that minimise
# angular momentum and speed — with a tiny CMA-ES budget, serially. `aerobat optimize gait`
# runs the real thing (a few hundred rollouts, on all cores or a Ray cluster).

# %%
from aerobat.optimize import Budget, gait_problem, make_evaluator, run_cmaes

problem = gait_problem("mimic", settings.with_overrides(sim={"t_end_s": 0.3}))
evaluator = make_evaluator(workers=1)
try:
    result = run_cmaes(problem, evaluator, OUT / "gait", Budget(evaluations=8, popsize=4), seed=1)
finally:
    evaluator.close()
print(f"best cost {result['cost']:.4g} after {result['evaluations']} rollouts:")
print({k: round(v, 3) for k, v in result["parameters"].items()})

# %% [markdown]
# ## 6. Animate
#
# The flight of section 3, seen from the side, four times slower than real time, with the
# cycle-mean aero force and the weight drawn to scale. `.mp4` works too (imageio-ffmpeg);
# the CLI is `aerobat animate quickstart_out/flight.h5 --out flight.mp4 --view side --forces`.

# %%
gif = traj.animate(OUT / "flight.gif", t_end=0.3, view="side", forces=True, size_px=(480, 352))
print("wrote", gif, f"({gif.stat().st_size / 1e3:.0f} kB)")

# %% [markdown]
# ## 7. Learn on it: `aerobat/PitchHold-v0`
#
# A Gymnasium environment on the same compiled kernel: actions set the FDC references,
# observations are pitch, pitch rate, body velocity, crank phase and FDC lengths, the reward
# is minus the squared pitch error. The seed's stabiliser K_c (eq. 22) as a policy: in the
# `gains` mode the policy hands K_c to the kernel, which applies it at every RK stage, so this
# is the flight of `aerobat simulate --controller pitch --kc-mm-per-deg 0.42,-0.26,-0.38,-0.097`.

# %%
import gymnasium as gym

import aerobat.envs  # noqa: F401  (registers aerobat/PitchHold-v0)

KC_MM_PER_DEG = (0.42, -0.26, -0.38, -0.097)  # the seed's gains
closed = settings.with_overrides(
    control={"controller": "pitch", "kc_mm_per_deg": KC_MM_PER_DEG}, sim={"t_end_s": 1.0}
)
# tumble_deg=None: replay the whole flight, even if it tumbles (an episode would end there)
env = gym.make(
    "aerobat/PitchHold-v0", settings=closed, action_mode="gains", episode_s=1.0, tumble_deg=None
)
policy = env.unwrapped.stabiliser_policy(KC_MM_PER_DEG)
obs, info = env.reset(options={"pitch_deg": 33.0, "wind_m_s": closed.aero.wind_m_s})
pitch_env, total = [info["pitch_deg"]], 0.0  # the observation's pitch is float32, rad
done = False
while not done:
    obs, reward, terminated, truncated, info = env.step(policy(obs))
    pitch_env.append(info["pitch_deg"])
    total += reward
    done = terminated or truncated
env.close()
reference = simulate(design, closed)  # the kernel's own stabiliser
spacing = float(reference["t"][1] - reference["t"][0])  # the saved samples' spacing, s
beat = round(env.unwrapped.control_period_s / spacing)
n = min(len(pitch_env), len(reference["pitch"][::beat]))
gap = np.max(np.abs(np.array(pitch_env[:n]) - np.degrees(reference["pitch"][::beat][:n])))
print(f"episode return {total:.4f} ({info['status']}); largest pitch gap to simulate: {gap:.2e}°")

# %% [markdown]
# A policy on the references themselves holds them over its control period (once per
# wingbeat by default; `control_period_s` sets it). N environments step in parallel on
# threads: `gym.make_vec("aerobat/PitchHold-v0", num_envs=N)`.

# %%
envs = gym.make_vec("aerobat/PitchHold-v0", num_envs=2, episode_s=0.3)
obs, _ = envs.reset(seed=0)
for _ in range(3):
    obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
print("random actions, rewards:", np.round(rewards, 4), "truncated:", truncated)
envs.close()
