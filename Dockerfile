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
# The versions of the stack, as labels; the build fails if Debian's packages move under them.
ARG DOLFINX_VERSION=0.9.0 PETSC_VERSION=3.22.5 GMSH_VERSION=4.13.1 PYVISTA_VERSION=0.44.1
LABEL org.opencontainers.image.title="warpweft" \
      org.opencontainers.image.version="0.1.0" \
      org.opencontainers.image.base.name="debian:trixie" \
      io.warpweft.dolfinx.version="${DOLFINX_VERSION}" \
      io.warpweft.petsc.version="${PETSC_VERSION}" \
      io.warpweft.gmsh.version="${GMSH_VERSION}" \
      io.warpweft.pyvista.version="${PYVISTA_VERSION}"
RUN warpweft --version | grep -qx "dolfinx ${DOLFINX_VERSION}" \
 && warpweft --version | grep -qx "petsc ${PETSC_VERSION}" \
 && warpweft --version | grep -qx "gmsh ${GMSH_VERSION}" \
 && warpweft --version | grep -qx "pyvista ${PYVISTA_VERSION}"
# Compile the forms of the shipped cases into the image's JIT cache, so a first run pays none.
RUN for case in paper paper-slip; do \
      warpweft run "$case" --nx 2 --ny 2 --quiet --out "/tmp/warm/$case" || exit 1; \
    done && rm -rf /tmp/warm
WORKDIR /work
CMD ["warpweft", "--help"]
