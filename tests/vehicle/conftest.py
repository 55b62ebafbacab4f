import pytest

from ulmlpv.vehicle import Vehicle


@pytest.fixture(scope="module", params=["sedan", "bmw_m8"])
def preset(request):
    return request.param


@pytest.fixture(scope="module")
def vehicles():
    return {name: Vehicle.from_preset(name) for name in ("sedan", "bmw_m8")}
