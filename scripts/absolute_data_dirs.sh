# Sourced by the scripts before they change directory: a relative data or cache folder means the
# one named where the command was given (crowdenv.data resolves it the same way in Python).
for var in CROWDNAV_DATA_DIR CROWDNAV_CACHE_DIR; do
  if [ -n "${!var:-}" ] && [ "${!var#/}" = "${!var}" ]; then export "$var=$PWD/${!var}"; fi
done
