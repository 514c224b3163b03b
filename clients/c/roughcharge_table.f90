! roughcharge C evaluator: Fortran 2018 iso_c_binding interface (see roughcharge_table.h).
!
! Link with roughcharge_table.c (compiled by any C99 compiler, with -ffp-contract=off) and
! libm. rc_open / rc_error_message wrap the C strings; rc_table_charge, rc_table_charge_pp
! and rc_table_close
! are the C functions themselves. Units: SI (m, m/s, m^2, C).
!
!   use roughcharge_table
!   type(c_ptr) :: t
!   character(len=512) :: msg
!   t = rc_open("table.rctable", msg)          ! c_null_ptr on error, reason in msg
!   status = rc_table_charge(t, int(n, c_size_t), u, r, q, dq, area, q_after)
!   if (status /= 0) print *, rc_error_message(t)
!   ! a particle-particle table (collision kind 1):
!   status = rc_table_charge_pp(t, int(n, c_size_t), u, r_a, r_b, q_a, q_b, dq_a, dq_b, area, &
!                               q_a_after, q_b_after)
!   call rc_table_close(t)
module roughcharge_table
  use, intrinsic :: iso_c_binding, only: c_ptr, c_char, c_int, c_size_t, c_double, &
                                         c_null_char, c_null_ptr, c_associated, c_f_pointer
  implicit none
  private
  public :: rc_open, rc_error_message, rc_table_charge, rc_table_charge_pp, rc_table_close, &
            rc_table_open

  interface
    function rc_table_open(path, err, errlen) bind(c, name="rc_table_open") result(t)
      import :: c_ptr, c_char, c_size_t
      character(kind=c_char), intent(in) :: path(*)
      character(kind=c_char), intent(out) :: err(*)
      integer(c_size_t), value :: errlen
      type(c_ptr) :: t
    end function rc_table_open

    ! charge_C may be absent (NULL: uncharged particles)
    function rc_table_charge(t, n, normal_velocity_m_s, radius_m, charge_C, delta_charge_C, &
                             real_contact_area_m2, charge_after_C) &
        bind(c, name="rc_table_charge") result(status)
      import :: c_ptr, c_size_t, c_double, c_int
      type(c_ptr), value :: t
      integer(c_size_t), value :: n
      real(c_double), intent(in) :: normal_velocity_m_s(*), radius_m(*)
      real(c_double), intent(in), optional :: charge_C(*)
      real(c_double), intent(out) :: delta_charge_C(*), real_contact_area_m2(*), charge_after_C(*)
      integer(c_int) :: status
    end function rc_table_charge

    ! particle-particle: charge_C and charge_b_C may be absent (NULL: uncharged particles)
    function rc_table_charge_pp(t, n, normal_velocity_m_s, radius_m, radius_b_m, charge_C, &
                                charge_b_C, delta_charge_C, delta_charge_b_C, &
                                real_contact_area_m2, charge_after_C, charge_b_after_C) &
        bind(c, name="rc_table_charge_pp") result(status)
      import :: c_ptr, c_size_t, c_double, c_int
      type(c_ptr), value :: t
      integer(c_size_t), value :: n
      real(c_double), intent(in) :: normal_velocity_m_s(*), radius_m(*), radius_b_m(*)
      real(c_double), intent(in), optional :: charge_C(*), charge_b_C(*)
      real(c_double), intent(out) :: delta_charge_C(*), delta_charge_b_C(*)
      real(c_double), intent(out) :: real_contact_area_m2(*), charge_after_C(*)
      real(c_double), intent(out) :: charge_b_after_C(*)
      integer(c_int) :: status
    end function rc_table_charge_pp

    function c_rc_table_error(t) bind(c, name="rc_table_error") result(msg)
      import :: c_ptr
      type(c_ptr), value :: t
      type(c_ptr) :: msg
    end function c_rc_table_error

    subroutine rc_table_close(t) bind(c, name="rc_table_close")
      import :: c_ptr
      type(c_ptr), value :: t
    end subroutine rc_table_close

    pure function c_strlen(s) bind(c, name="strlen") result(n)
      import :: c_ptr, c_size_t
      type(c_ptr), value, intent(in) :: s
      integer(c_size_t) :: n
    end function c_strlen
  end interface

contains

  !> Open and verify a table file; c_null_ptr on error with the reason in msg.
  function rc_open(path, msg) result(t)
    character(len=*), intent(in) :: path
    character(len=*), intent(out) :: msg
    type(c_ptr) :: t
    character(kind=c_char) :: buf(512)
    integer :: k
    t = rc_table_open(trim(path) // c_null_char, buf, int(size(buf), c_size_t))
    msg = ""
    do k = 1, min(size(buf), len(msg))
      if (buf(k) == c_null_char) exit
      msg(k:k) = buf(k)
    end do
  end function rc_open

  !> The message of the last failing call on t.
  function rc_error_message(t) result(msg)
    type(c_ptr), intent(in) :: t
    character(len=:), allocatable :: msg
    type(c_ptr) :: p
    character(kind=c_char), pointer :: chars(:)
    integer :: n, k
    p = c_rc_table_error(t)
    msg = ""
    if (.not. c_associated(p)) return
    n = int(c_strlen(p))
    call c_f_pointer(p, chars, [n])
    msg = repeat(" ", n)
    do k = 1, n
      msg(k:k) = chars(k)
    end do
  end function rc_error_message

end module roughcharge_table
