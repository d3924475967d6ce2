"""What the manager learns from: its own episodic reward, computed from the events it received."""
