"""Tests of tuner.harness."""
