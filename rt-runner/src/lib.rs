//! rt-runner library
