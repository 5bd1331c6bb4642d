"""The paper's shortest-path cover cache: a distance oracle for networks whose full matrix does not fit."""
