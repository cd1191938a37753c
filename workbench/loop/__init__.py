"""The closed loop: plant + measurement + observer + controller + disturbance, designs and scenarios."""
