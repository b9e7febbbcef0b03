"""Shared test settings."""

import warnings

# Gymnasium's checker warns about unbounded Box spaces; sdql's observations are
# physical quantities without natural bounds, which is a documented choice.
warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value.*")
