//! hifihead-morph: see ARCHITECTURE.md. (Skeleton: filled in by its issue.)
