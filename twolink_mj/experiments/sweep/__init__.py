"""``twolink sweep``: robustness sweeps over plants, disturbances, designs and limits."""
