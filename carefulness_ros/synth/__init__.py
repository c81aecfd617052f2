"""Synthetic iCub-eye sessions: a seated person transporting glasses, seen by the robot's camera."""
