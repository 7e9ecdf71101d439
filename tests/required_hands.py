"""The hands every release must register (one list, used by the per-hand and the CLI tests)."""

REQUIRED: tuple[str, ...] = (
    "human",
    "human_left",
    "sdh8",
    "sdh",
    "allegro",
    "allegro_left",
    "dex3",
    "dex3_left",
    "panda_hand",
    "pr2_gripper",
    "baxter_gripper",
    "sake_gripper",
    "tiago_pro_gripper",
    "ur5",
)
