"""The post-grasp framework (Paolini et al.): belief, task requirements, decisions."""
