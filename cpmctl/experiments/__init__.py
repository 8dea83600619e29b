"""The paper's experiments reproduced through the real pipeline (issue 7)."""
