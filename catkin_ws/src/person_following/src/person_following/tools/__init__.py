"""Tools that measure the runtime (bench, compare, evaluate, quality, graph) and the CLIs."""
