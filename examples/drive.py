"""Drive the CubeSwap environment with the shipped planner: the loop a robot stack would run."""

import gymnasium as gym

import neuroplanner
from neuroplanner.world.render import listing

env = gym.make(neuroplanner.ENV_ID, p=0.45)  # every primitive fails with probability 0.45
planner = neuroplanner.load_planner("swap-memory")  # the shipped model, from any directory

obs, info = env.reset(seed=3)
planner.reset()
actions, failed = [], []
while True:
    action = planner.act(obs)  # the next primitive, chosen from the observation history
    obs, reward, terminated, truncated, info = env.step(action)
    actions.append(action)
    failed.append(info["failed"])
    if terminated or truncated:
        break
print(listing(actions, failed))
print(
    f"solved: {info['solved']}, steps: {len(actions)}, shield interventions: "
    f"{planner.interventions}"
)

# A plain dict works too: cube positions (None while held), the held cube, the temp cell.
planner.reset()
print(planner.act({"A": (3, 4), "B": (7, 1), "held": None, "temp": (0, 9)}))
