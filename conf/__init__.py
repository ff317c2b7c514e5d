# Makes conf/ the package armesh.conf (see pyproject.toml), so that the configs ship in
# the wheel and armesh.train finds them the same way in an editable and a plain install.
