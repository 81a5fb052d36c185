//! Analysis of load histories: statistics, peaks, Lindqvist, scaling.
