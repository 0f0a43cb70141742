#!/usr/bin/env bash
# Run a command under mpiexec with only rank 0's standard output shown (others' exit codes count).
rank=${PMI_RANK:-${OMPI_COMM_WORLD_RANK:-0}}
if [ "$rank" -ne 0 ]; then exec "$@" >/dev/null; fi
exec "$@"
