//! Broken-ice fields of square floes (SPEC §2.9).
