# warpweft: FEniCSx solver for woven textile composites with warp/weft frictional contact.
# Everything comes from Debian trixie's packages; the list lives in docker/packages.txt.
FROM debian:trixie AS env

ARG DEBIAN_FRONTEND=noninteractive
COPY docker/packages.txt /tmp/packages.txt
RUN apt-get update \
 && grep -v '^#' /tmp/packages.txt | xargs apt-get install -y \
 && rm -rf /var/lib/apt/lists/* /tmp/packages.txt

# MPI as root inside the container, one BLAS thread per rank, a writable JIT cache.
ENV OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OMPI_MCA_rmaps_base_oversubscribe=1 \
    OPENBLAS_NUM_THREADS=1 \
    OMP_NUM_THREADS=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    XDG_CACHE_HOME=/var/cache/warpweft \
    MPLBACKEND=Agg
RUN mkdir -p /var/cache/warpweft && chmod 1777 /var/cache/warpweft

# The installed package (the launcher uses the 'env' stage and mounts the checkout instead).
FROM env
COPY . /opt/warpweft
RUN pip install --break-system-packages --no-deps --no-build-isolation /opt/warpweft
WORKDIR /work
CMD ["warpweft", "--help"]
