//! hifihead-capture: see ARCHITECTURE.md. (Skeleton: filled in by its issue.)
