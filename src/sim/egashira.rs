//! Egashira constitutive functions (being built).
