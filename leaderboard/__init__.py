"""The cartbench leaderboard: submission store, scoring against hidden labels, publishing."""
