# For `snakemake --sdm conda`: the package and its scientific stack. The repo's own venv (make demo) is the
# tested path; this file mirrors pyproject.toml's dependencies.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - numpy>=1.26
  - scipy>=1.11
  - meshio>=5.3
  - h5py>=3.9
  - matplotlib>=3.8
  - pyyaml>=6
  - jsonschema>=4
  - threadpoolctl>=3.1
  - calculix
  - pip
  - pip:
      - cholespy
      - pypardiso
      - --editable ..
